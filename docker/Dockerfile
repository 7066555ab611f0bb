# syntax=docker/dockerfile:1
# trajplan: CPU image serving REST (8000) and gRPC (50051) from one process.
#
#   docker build -f docker/Dockerfile -t trajplan:0.1.0 .        (from the repository root)
#   docker run --rm -p 8000:8000 -p 50051:50051 --cpus 2 trajplan:0.1.0
#
# Reproducible: the base image is pinned by version (the interpreter the test suite runs on) and every Python
# package by exact version (docker/constraints.txt: the whole runtime dependency closure).
ARG PYTHON_IMAGE=python:3.11.7-slim-bookworm

FROM ${PYTHON_IMAGE} AS build
ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PYTHONDONTWRITEBYTECODE=1
RUN python -m venv /opt/venv
ENV PATH=/opt/venv/bin:$PATH
COPY docker/constraints.txt /tmp/constraints.txt
# torch==2.13.0 as the CPU-only build, from PyTorch's CPU wheel index (https://download.pytorch.org/whl/cpu):
# the default PyPI wheel pulls in several GB of CUDA libraries this image never uses. Installed first, so the
# constrained install below finds torch==2.13.0 (+cpu) already satisfied and never fetches the CUDA build.
RUN pip install --index-url https://download.pytorch.org/whl/cpu torch==2.13.0
# Dependencies before the source, so editing the code does not invalidate this layer.
RUN grep -v '^torch==' /tmp/constraints.txt | grep -v '^#' > /tmp/deps.txt \
 && pip install -c /tmp/constraints.txt -r /tmp/deps.txt
WORKDIR /src
COPY pyproject.toml README.md ./
COPY service/ service/
RUN pip install -c /tmp/constraints.txt --no-deps . \
 && pip check

FROM ${PYTHON_IMAGE}
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    TRAJPLAN_MODEL_DIR=/app/model_store
RUN groupadd --system --gid 10001 trajplan \
 && useradd --system --uid 10001 --gid trajplan --home-dir /app --no-create-home --shell /usr/sbin/nologin trajplan
COPY --from=build /opt/venv /opt/venv
WORKDIR /app
# The shipped warm-start model: model_store/<robot>/<version>/ (weights, config, normalisation, metrics).
COPY --chown=root:root model_store/ /app/model_store/
USER 10001:10001
EXPOSE 8000 50051
HEALTHCHECK --interval=10s --timeout=3s --start-period=120s --retries=3 \
    CMD ["python", "-c", "import sys, urllib.request; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=2).status == 200 else 1)"]
ENTRYPOINT ["trajplan", "serve", "--host", "0.0.0.0", "--http-port", "8000", "--grpc-port", "50051"]
