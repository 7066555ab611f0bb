"""The `trajplan` command: `plan` requests from a file or stdin, `serve` the REST and gRPC service."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from trajplan.errors import InvalidRequest, TrajplanError


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="trajplan", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)

    plan_cmd = commands.add_parser("plan", help="plan one request object or a JSON array of them")
    plan_cmd.add_argument("file", help="JSON file, or - for stdin")

    serve_cmd = commands.add_parser("serve", help="serve REST and gRPC in one process")
    serve_cmd.add_argument("--host", default=None)
    serve_cmd.add_argument("--http-port", type=int, default=None)
    serve_cmd.add_argument("--grpc-port", type=int, default=None)

    args = parser.parse_args(argv)
    if args.command == "plan":
        return _plan(args.file)
    if args.command == "serve":
        from trajplan.main import serve

        return serve(host=args.host, http_port=args.http_port, grpc_port=args.grpc_port)
    return 2  # unreachable: argparse requires a command


def _plan(path: str) -> int:
    try:
        if path == "-":
            text = sys.stdin.read()
        else:
            with open(path, encoding="utf-8") as handle:
                text = handle.read()
    except OSError as exc:
        print(f"trajplan: cannot read {path}: {exc.strerror}", file=sys.stderr)
        return 2
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        print(f"trajplan: {path} is not JSON: {exc.msg} at line {exc.lineno} column {exc.colno}", file=sys.stderr)
        return 2

    from trajplan.runtime.local import LocalPlanner

    planner = LocalPlanner()
    if isinstance(data, list):
        json.dump([_plan_one(planner, item) for item in data], sys.stdout)
        sys.stdout.write("\n")
        return 0
    outcome = _plan_one(planner, data)
    if "error" in outcome:
        error = outcome["error"]
        where = f"{error['field']}: " if "field" in error else ""
        print(f"trajplan: invalid request: {where}{error['message']}", file=sys.stderr)
        return 1
    json.dump(outcome, sys.stdout)
    sys.stdout.write("\n")
    return 0


def _plan_one(planner: Any, data: Any) -> dict[str, Any]:
    from trajplan.api.schemas import parse_request

    try:
        request = parse_request(data)
        problem = request.to_problem()
        result = planner.plan(problem, refine=request.refine, sample_rate_hz=request.sample_rate_hz)
    except InvalidRequest as exc:
        return {"error": exc.to_dict()}
    except TrajplanError as exc:
        return {"error": exc.to_dict()}
    return result.to_dict()


if __name__ == "__main__":
    raise SystemExit(main())
