"""The `trajplan` command: `plan` requests from a file or stdin, `serve` the REST and gRPC service."""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

from trajplan.errors import TrajplanError


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="trajplan", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)

    plan_cmd = commands.add_parser("plan", help="plan one request object or a JSON array of them")
    plan_cmd.add_argument("file", help="JSON file, or - for stdin")

    serve_cmd = commands.add_parser("serve", help="serve REST and gRPC in one process")
    serve_cmd.add_argument("--host", default=None)
    serve_cmd.add_argument("--http-port", type=int, default=None)
    serve_cmd.add_argument("--grpc-port", type=int, default=None)

    bench_cmd = commands.add_parser("bench", help="compare trajplan with its peers on held-out cases")
    bench_cmd.add_argument("--lengths", default="6,12,24,48", help="comma-separated waypoint counts")
    bench_cmd.add_argument("--cases", type=int, default=20, help="cases per length")
    bench_cmd.add_argument("--out", required=True, help="output folder")
    bench_cmd.add_argument("--methods", default=None, help="comma-separated subset of the methods")
    bench_cmd.add_argument("--model-store", default="model_store", help="where the learned models are")

    args = parser.parse_args(argv)
    if args.command == "plan":
        return _plan(args.file)
    if args.command == "serve":
        from trajplan.main import serve

        return serve(host=args.host, http_port=args.http_port, grpc_port=args.grpc_port)
    if args.command == "bench":
        return _bench(args)
    return 2  # unreachable: argparse requires a command


def _bench(args: argparse.Namespace) -> int:
    from pathlib import Path

    from trajplan.bench.run import METHODS, load_predictors, run_benchmark

    try:
        lengths = [int(x) for x in args.lengths.split(",")]
    except ValueError:
        print(f"trajplan: --lengths must be integers separated by commas, got {args.lengths!r}", file=sys.stderr)
        return 2
    if any(n < 2 for n in lengths) or args.cases < 1:
        print("trajplan: --lengths must be ≥ 2 and --cases ≥ 1", file=sys.stderr)
        return 2
    methods = args.methods.split(",") if args.methods else None
    unknown = sorted(set(methods or []) - set(METHODS))
    if unknown:
        print(f"trajplan: unknown methods {unknown}; known: {', '.join(METHODS)}", file=sys.stderr)
        return 2
    predictors = load_predictors(Path(args.model_store))
    run_benchmark(lengths, args.cases, Path(args.out), predictors, methods,
                  progress=lambda line: print(line, file=sys.stderr, flush=True))
    print(Path(args.out, "report.md").read_text())
    return 0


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

    from trajplan.core.sqp import SqpSolver

    cache = SqpSolver()
    if isinstance(data, list):
        json.dump([_plan_one(cache, item) for item in data], sys.stdout)
        sys.stdout.write("\n")
        return 0
    outcome = _plan_one(cache, data)
    if "error" in outcome:
        error = outcome["error"]
        where = f"{error['field']}: " if "field" in error else ""
        print(f"trajplan: invalid request: {where}{error['message']}", file=sys.stderr)
        return 1
    json.dump(outcome, sys.stdout)
    sys.stdout.write("\n")
    return 0


def _plan_one(cache: Any, data: Any) -> dict[str, Any]:
    """One request's response dict, or {"error": ...}; samples stay under the service's default cap."""
    from trajplan.api.schemas import parse_request
    from trajplan.core.planner import plan
    from trajplan.core.problem import DEFAULT_MAX_SAMPLES
    from trajplan.runtime.service import capped_samples

    try:
        request = parse_request(data)
        begin = time.perf_counter()
        problem = request.to_problem()
        ik_ms = (time.perf_counter() - begin) * 1e3
        rate = request.sample_rate_hz
        if rate is not None:
            problem.check_sample_budget(rate, DEFAULT_MAX_SAMPLES)
        result = plan(
            problem, cache, refine=request.refine, knots_per_interval=request.knots_per_interval
        ).to_dict()
        result["warm_start_note"] = (
            "trajplan plan loads no model: planned from the heuristic start" if request.warm_start == "model" else None
        )
        if request.poses is not None:
            result["waypoints"] = problem.waypoints.tolist()
            result["timings_ms"]["ik"] = ik_ms
        if rate is not None:
            result["samples"] = capped_samples(result["knots"], result["coefficients"], rate, DEFAULT_MAX_SAMPLES)
    except TrajplanError as exc:
        return {"error": exc.to_dict()}
    return result


if __name__ == "__main__":
    raise SystemExit(main())
