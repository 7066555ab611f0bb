"""Generate the committed gRPC stubs in `trajplan/api/proto/` from `proto/trajplan/v1/planner.proto`.

    python -m trajplan.api.proto_gen          # rewrite the committed stubs
    python -m trajplan.api.proto_gen --check  # exit 1 when they differ from a fresh generation

protoc writes `trajplan/v1/planner_pb2*.py` with absolute imports of `trajplan.v1`; the stubs live flat in
`trajplan.api.proto`, so that import is rewritten. The proto's own path (`trajplan/v1/planner.proto`) is kept in
the descriptors, which is what reflection clients see. Needs grpcio-tools (a dev dependency).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]
PROTO_ROOT = REPO / "proto"
PROTO_FILE = "trajplan/v1/planner.proto"
STUB_DIR = Path(__file__).resolve().parent / "proto"
STUB_NAMES = ("planner_pb2.py", "planner_pb2.pyi", "planner_pb2_grpc.py")
_GENERATED_IMPORT = "from trajplan.v1 import planner_pb2"
_PACKAGE_IMPORT = "from trajplan.api.proto import planner_pb2"
_INIT_TEXT = '"""Generated gRPC stubs of proto/trajplan/v1/planner.proto: python -m trajplan.api.proto_gen."""\n'


def generate() -> dict[str, str]:
    """Run protoc into a temporary folder; returns {file name: text} of the stubs, imports rewritten."""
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
            stubs[name] = text.replace(_GENERATED_IMPORT, _PACKAGE_IMPORT)
    return stubs


def differences(stub_dir: Path = STUB_DIR) -> list[str]:
    """Names of committed stubs that differ from (or are missing against) a fresh generation."""
    fresh = generate()
    return [name for name, text in fresh.items() if not (stub_dir / name).is_file()
            or (stub_dir / name).read_text() != text]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true", help="only compare with the committed stubs")
    args = parser.parse_args(argv)
    if args.check:
        stale = differences()
        if stale:
            print(f"stale gRPC stubs: {', '.join(stale)}; run python -m trajplan.api.proto_gen", file=sys.stderr)
            return 1
        return 0
    STUB_DIR.mkdir(parents=True, exist_ok=True)
    for name, text in generate().items():
        (STUB_DIR / name).write_text(text)
    init = STUB_DIR / "__init__.py"
    if not init.exists():
        init.write_text(_INIT_TEXT)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
