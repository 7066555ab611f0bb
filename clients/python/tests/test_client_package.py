"""The client package stands alone: exactly its five dependencies, stubs that match a fresh generation, no import
of the server package (nor torch, pinocchio, fastapi, pydantic) even while it plans, and the one install command
that the README and CI share installs it."""

from __future__ import annotations

import re
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

CLIENT_ROOT = Path(__file__).resolve().parents[1]
REPO = CLIENT_ROOT.parents[1]
SERVER_ONLY = ("trajplan", "torch", "pinocchio", "fastapi", "pydantic", "casadi", "uvicorn")


def test_the_only_dependencies_are_httpx_grpcio_protobuf_numpy_and_scipy() -> None:
    project = tomllib.loads((CLIENT_ROOT / "pyproject.toml").read_text())["project"]
    names = {re.split(r"[\s<>=!~;\[]", requirement, maxsplit=1)[0].lower() for requirement in project["dependencies"]}
    assert project["name"] == "trajplan-client"
    assert names == {"httpx", "grpcio", "protobuf", "numpy", "scipy"}
    assert (CLIENT_ROOT / "trajplan_client" / "py.typed").is_file()


def test_the_committed_stubs_match_a_fresh_generation() -> None:
    from trajplan.api import proto_gen  # runs grpc_tools' protoc, installed wherever the tests run

    assert proto_gen.differences(proto_gen.CLIENT) == [], "stale client stubs: run python -m trajplan.api.proto_gen"
    stub = (proto_gen.CLIENT.directory / "planner_pb2_grpc.py").read_text()
    assert "from trajplan_client.proto import planner_pb2" in stub and "trajplan.api" not in stub


def test_readme_and_ci_install_the_client_with_the_same_command() -> None:
    first_block = re.search(r"```bash\n(.*?)```", (REPO / "README.md").read_text(), flags=re.S)
    assert first_block is not None
    readme_install = first_block.group(1).splitlines()[0].split("#")[0].strip()
    ci_install = next(line for line in (REPO / ".ci" / "run").read_text().splitlines() if line.startswith("pip "))
    assert readme_install == ci_install.strip() == "pip install -e '.[dev]' -e ./clients/python"


def test_the_client_plans_with_the_server_package_unimportable(server) -> None:
    """A subprocess in which importing any server-only package fails plans over REST and gRPC."""
    code = textwrap.dedent(f"""
        import importlib.abc, sys
        BLOCKED = {SERVER_ONLY!r}

        class Blocker(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in BLOCKED:
                    raise ImportError(f"{{name}} imported by the client")
                return None

        sys.meta_path.insert(0, Blocker())
        import numpy as np
        from trajplan_client import GrpcClient, PlanRequest, RestClient

        request = PlanRequest(waypoints=[[0] * 6, [0.5] * 6], jerk_weight=0.5)
        with RestClient({server.rest_url!r}) as rest, GrpcClient({server.grpc_target!r}) as grpc_client:
            for plan in (rest.plan(request), grpc_client.plan(request)):
                assert np.allclose(plan.to_bspline()(plan.waypoint_times), [[0] * 6, [0.5] * 6], atol=1e-6)
        print(sorted(m for m in sys.modules if m.split(".")[0] in BLOCKED))
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


def test_the_error_metadata_keys_are_the_servers() -> None:
    from trajplan.api import grpc as server_grpc
    from trajplan_client import errors

    assert (errors.ERROR_TYPE_KEY, errors.ERROR_FIELD_KEY, errors.ERROR_RETRY_AFTER_KEY) == (
        server_grpc.ERROR_TYPE_KEY, server_grpc.ERROR_FIELD_KEY, server_grpc.ERROR_RETRY_AFTER_KEY
    )


def test_the_models_have_every_field_of_the_servers_schemas() -> None:
    """A field the server's request or response gains is a field of the client's model too."""
    import dataclasses

    from trajplan.api.schemas import PlanRequestModel, PlanResponseModel
    from trajplan_client import PlanRequest, PlanResponse

    assert set(PlanRequestModel.model_fields) <= {f.name for f in dataclasses.fields(PlanRequest)}
    assert set(PlanResponseModel.model_fields) <= {f.name for f in dataclasses.fields(PlanResponse)}
