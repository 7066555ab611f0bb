"""Generate the committed gRPC stubs from `proto/trajplan/v1/planner.proto`: the server's in `trajplan/api/proto/`
and the client package's in `clients/python/trajplan_client/proto/` (the client must not import `trajplan`).

    python -m trajplan.api.proto_gen          # rewrite both copies of the committed stubs
    python -m trajplan.api.proto_gen --check  # exit 1 when either differs from a fresh generation

protoc writes `trajplan/v1/planner_pb2*.py` with absolute imports of `trajplan.v1`; each copy lives flat in its
package, so that import is rewritten. The proto's own path (`trajplan/v1/planner.proto`) is kept in the
descriptors, which is what reflection clients see (and the two copies, being identical, can share one process's
descriptor pool). Needs grpcio-tools (a dev dependency).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]
PROTO_ROOT = REPO / "proto"
PROTO_FILE = "trajplan/v1/planner.proto"
STUB_NAMES = ("planner_pb2.py", "planner_pb2.pyi", "planner_pb2_grpc.py")
_GENERATED_IMPORT = "from trajplan.v1 import planner_pb2"
_INIT_TEXT = '"""Generated gRPC stubs of proto/trajplan/v1/planner.proto: python -m trajplan.api.proto_gen."""\n'


@dataclass(frozen=True)
class StubTarget:
    """One committed copy of the stubs: its folder and the package name its modules import each other by."""

    directory: Path
    package: str


SERVER = StubTarget(Path(__file__).resolve().parent / "proto", "trajplan.api.proto")
CLIENT = StubTarget(REPO / "clients" / "python" / "trajplan_client" / "proto", "trajplan_client.proto")
TARGETS = (SERVER, CLIENT)
STUB_DIR = SERVER.directory


def generate(target: StubTarget = SERVER) -> dict[str, str]:
    """Run protoc into a temporary folder; returns {file name: text} of the stubs, imports rewritten for `target`."""
    from grpc_tools import protoc

    with tempfile.TemporaryDirectory() as tmp:
        include = str(Path(protoc.__file__).parent / "_proto")
        code = protoc.main(
            [
                "grpc_tools.protoc",
                f"-I{PROTO_ROOT}",
                f"-I{include}",
                f"--python_out={tmp}",
                f"--pyi_out={tmp}",
                f"--grpc_python_out={tmp}",
                str(PROTO_ROOT / PROTO_FILE),
            ]
        )
        if code != 0:
            raise RuntimeError(f"protoc failed with exit code {code}")
        generated = Path(tmp) / "trajplan" / "v1"
        stubs = {}
        for name in STUB_NAMES:
            text = (generated / name).read_text()
            stubs[name] = text.replace(_GENERATED_IMPORT, f"from {target.package} import planner_pb2")
    return stubs


def differences(target: StubTarget = SERVER) -> list[str]:
    """Names of `target`'s committed stubs that differ from (or are missing against) a fresh generation."""
    fresh = generate(target)
    stub_dir = target.directory
    return [name for name, text in fresh.items() if not (stub_dir / name).is_file()
            or (stub_dir / name).read_text() != text]


def write(target: StubTarget) -> None:
    """Rewrite `target`'s committed stubs (and its `__init__.py` when it has none)."""
    target.directory.mkdir(parents=True, exist_ok=True)
    for name, text in generate(target).items():
        (target.directory / name).write_text(text)
    init = target.directory / "__init__.py"
    if not init.exists():
        init.write_text(_INIT_TEXT)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true", help="only compare with the committed stubs")
    args = parser.parse_args(argv)
    if not args.check:
        for target in TARGETS:
            write(target)
        return 0
    stale = [f"{target.package}.{name}" for target in TARGETS for name in differences(target)]
    if stale:
        print(f"stale gRPC stubs: {', '.join(stale)}; run python -m trajplan.api.proto_gen", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
