# syntax=docker/dockerfile:1
# trajplan: CPU image serving REST (8000) and gRPC (50051) from one process, the shipped model inside.
#
#   docker build -f docker/Dockerfile -t trajplan:0.1.0 .        (from the repository root)
#   docker run --rm -p 8000:8000 -p 50051:50051 --cpus 2 trajplan:0.1.0
#
# Reproducible: the base image is pinned by version (the interpreter the test suite runs on) and every Python
# package by exact version (docker/constraints.txt). Only the serving dependencies are installed (pyproject's
# [project.dependencies]); the extras [bench], [train] and [dev] are not.
ARG PYTHON_IMAGE=python:3.11.7-slim-bookworm

FROM ${PYTHON_IMAGE} AS build
ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PYTHONDONTWRITEBYTECODE=1
RUN python -m venv /opt/venv
ENV PATH=/opt/venv/bin:$PATH
WORKDIR /src
COPY docker/constraints.txt /tmp/constraints.txt
COPY pyproject.toml README.md ./
# torch==2.13.0 as the CPU-only build, from PyTorch's CPU wheel index (https://download.pytorch.org/whl/cpu):
# the default PyPI wheel pulls in several GB of CUDA libraries this image never uses. Without its dependencies,
# which the constrained install below takes from PyPI at their pinned versions; that install finds
# torch==2.13.0 (+cpu) already satisfied and never fetches the CUDA build.
RUN pip install --no-deps --index-url https://download.pytorch.org/whl/cpu torch==2.13.0
# The serving dependencies, read from pyproject.toml, before the source: editing the code keeps this layer.
RUN python -c "import tomllib; print(*tomllib.load(open('pyproject.toml', 'rb'))['project']['dependencies'], sep='\n')" \
      > /tmp/serving.txt \
 && pip install -c /tmp/constraints.txt -r /tmp/serving.txt
# The package with its data: the robot profiles and the model store (service/trajplan/model_store links to
# model_store/; the installed package holds the files). No build isolation: the pinned setuptools builds it.
COPY service/ service/
COPY model_store/ model_store/
RUN pip install -c /tmp/constraints.txt --no-deps --no-build-isolation . \
 && pip check

FROM ${PYTHON_IMAGE}
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1
RUN groupadd --system --gid 10001 trajplan \
 && useradd --system --uid 10001 --gid trajplan --home-dir /app --no-create-home --shell /usr/sbin/nologin trajplan
COPY --from=build /opt/venv /opt/venv
# The engine's numba kernels compiled at build into a cache the service's user owns: numba only uses a cache
# directory it can write to (the installed sources' __pycache__ is root's), and a worker then loads the kernels
# in tenths of a second instead of compiling them (seconds) before it says ready. The cache is per CPU model: on
# a host with another CPU the first workers compile again (within the start period) and keep the result there.
ENV NUMBA_CACHE_DIR=/var/cache/trajplan/numba
RUN mkdir -p "$NUMBA_CACHE_DIR" \
 && python -c "from trajplan.core.sqp import SqpSolver; SqpSolver().warm_up()" \
 && chown -R 10001:10001 /var/cache/trajplan
WORKDIR /app
USER 10001:10001
EXPOSE 8000 50051
HEALTHCHECK --interval=10s --timeout=3s --start-period=120s --retries=3 \
    CMD ["python", "-c", "import sys, urllib.request; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=2).status == 200 else 1)"]
ENTRYPOINT ["trajplan", "serve", "--host", "0.0.0.0", "--http-port", "8000", "--grpc-port", "50051"]
