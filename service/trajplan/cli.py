"""The `trajplan` command: `plan` requests or a Pareto `front` from a file or stdin, `serve` the REST and gRPC
service, list the `robots`, `bench` it against its peers, `loadtest` a running server."""

from __future__ import annotations

import argparse
import importlib
import json
import math
import sys
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from trajplan.errors import TrajplanError

if TYPE_CHECKING:
    from trajplan.config import Settings
    from trajplan.core.problem import PlanProblem
    from trajplan.core.robot import RobotRegistry
    from trajplan.core.sqp import SqpSolver
    from trajplan.core.warm_start import IntervalPredictor
    from trajplan.runtime.requests import RequestOptions

# What each command needs beyond the serving install, by extra: {command: (extra, modules)}.
EXTRAS = {
    "bench": ("bench", ("toppra", "ruckig", "pymoo", "matplotlib")),
    "loadtest": ("bench", ("loadtest", "matplotlib")),
}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["loadtest"]:  # its own parser takes every argument after it (`trajplan loadtest --help`)
        return _loadtest(argv[1:])
    parser = argparse.ArgumentParser(prog="trajplan", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)

    plan_cmd = commands.add_parser("plan", help="plan one request object or a JSON array of them")
    plan_cmd.add_argument("file", help="JSON file, or - for stdin")

    front_cmd = commands.add_parser("front", help="plan one path for several jerk weights (the POST /front body)")
    front_cmd.add_argument("file", help="JSON file, or - for stdin")
    commands.add_parser("robots", help="print the robot profiles as GET /robots lists them (JSON)")

    serve_cmd = commands.add_parser("serve", help="serve REST and gRPC in one process")
    serve_cmd.add_argument("--host", default=None)
    serve_cmd.add_argument("--http-port", type=int, default=None)
    serve_cmd.add_argument("--grpc-port", type=int, default=None)

    bench_cmd = commands.add_parser("bench", help="compare trajplan with its peers on held-out cases")
    bench_cmd.add_argument("--lengths", default="6,12,24,48", help="comma-separated waypoint counts")
    bench_cmd.add_argument("--cases", type=int, default=20, help="cases per length")
    bench_cmd.add_argument("--out", required=True, help="output folder")
    bench_cmd.add_argument("--methods", default=None, help="comma-separated subset of the methods")
    bench_cmd.add_argument(
        "--model-store", default=None,
        help="where the learned models are; default: TRAJPLAN_MODEL_DIR, else the store installed with trajplan",
    )
    bench_cmd.add_argument(
        "--robot", default=None, help="robot profile to plan for (default: the default_robot setting, "
        "TRAJPLAN_DEFAULT_ROBOT)",
    )

    commands.add_parser("loadtest", add_help=False, help="open-loop load on a running server (loadtest --help)")

    args = parser.parse_args(argv)
    if args.command == "plan":
        return _plan(args.file)
    if args.command == "front":
        return _front(args.file)
    if args.command == "robots":
        return _robots()
    if args.command == "serve":
        from trajplan.main import serve

        return serve(host=args.host, http_port=args.http_port, grpc_port=args.grpc_port)
    if args.command == "bench":
        return _bench(args)
    return 2  # unreachable: argparse requires a command


def _missing_extra(command: str) -> bool:
    """True (and a line on stderr naming the extra to install) when `command`'s extra is not installed."""
    extra, modules = EXTRAS[command]
    missing = []
    for module in modules:
        try:
            importlib.import_module(module)
        except ImportError:
            missing.append(module)
    if missing:
        print(f"trajplan {command} needs the [{extra}] extra (missing: {', '.join(missing)}): "
              f"pip install 'trajplan[{extra}]'", file=sys.stderr)
    return bool(missing)


def _settings() -> Settings | None:
    """The service's settings (TRAJPLAN_* variables), or None after printing why they are refused."""
    from pydantic import ValidationError

    from trajplan.config import Settings, setting_errors

    try:
        return Settings.load()
    except ValidationError as exc:
        for line in setting_errors(exc):
            print(f"trajplan: {line}", file=sys.stderr)
        return None


def _loadtest(argv: list[str]) -> int:
    if _missing_extra("loadtest"):
        return 2
    from loadtest.cli import main as loadtest_main

    return loadtest_main(argv, prog="trajplan loadtest")


def _bench(args: argparse.Namespace) -> int:
    from pathlib import Path

    if _missing_extra("bench"):
        return 2

    from trajplan.bench.run import METHODS, load_predictors, run_benchmark
    from trajplan.runtime.model_store import store_location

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
    from trajplan.core.robot import available_robots

    settings = _settings()
    if settings is None:
        return 2
    robot = args.robot or settings.default_robot
    if robot not in available_robots():
        print(f"trajplan: unknown --robot {robot!r}; known: {', '.join(available_robots())}", file=sys.stderr)
        return 2
    predictors = load_predictors(Path(args.model_store) if args.model_store else store_location(settings), robot)
    run_benchmark(lengths, args.cases, Path(args.out), predictors, methods,
                  progress=lambda line: print(line, file=sys.stderr, flush=True), robot=robot)
    print(Path(args.out, "report.md").read_text())
    return 0


def _robots() -> int:
    """GET /robots of a server started with the same settings (environment): the shipped profiles, the
    operator's robots_dir, and the version of the model that server would load."""
    from trajplan.runtime.service import robot_list, stored_model

    settings = _settings()
    if settings is None:
        return 2
    registry, status = _registry(settings)
    if registry is None:
        return status
    try:
        listing = robot_list(registry, stored_model(settings))
    except (TrajplanError, ValueError) as exc:  # a profile of the operator's robots_dir that does not load
        print(f"trajplan: {exc}", file=sys.stderr)
        return 1
    json.dump(listing, sys.stdout)
    sys.stdout.write("\n")
    return 0


def _registry(settings: Settings) -> tuple[RobotRegistry | None, int]:
    """The robots a server with `settings` plans for (the shipped profiles and robots_dir), and 0; or None and
    exit status 1 after a one-line error (a profile name found twice)."""
    from trajplan.core.robot import RobotRegistry

    try:
        return RobotRegistry.scan(*([settings.robots_dir] if settings.robots_dir is not None else [])), 0
    except ValueError as exc:
        print(f"trajplan: {exc}", file=sys.stderr)
        return None, 1


def _read_json(path: str) -> tuple[Any, int]:
    """The JSON value in `path` (`-`: stdin) and 0, or None and exit status 2 after a one-line error."""
    try:
        if path == "-":
            text = sys.stdin.read()
        else:
            with open(path, encoding="utf-8") as handle:
                text = handle.read()
    except OSError as exc:
        print(f"trajplan: cannot read {path}: {exc.strerror}", file=sys.stderr)
        return None, 2
    try:
        return json.loads(text), 0
    except json.JSONDecodeError as exc:
        print(f"trajplan: {path} is not JSON: {exc.msg} at line {exc.lineno} column {exc.colno}", file=sys.stderr)
        return None, 2


def _invalid(error: dict[str, Any]) -> int:
    where = f"{error['field']}: " if "field" in error else ""
    print(f"trajplan: invalid request: {where}{error['message']}", file=sys.stderr)
    return 1


@dataclass(frozen=True)
class _Local:
    """What `trajplan plan` and `front` plan with, as `serve` would: the settings' robots (the shipped ones and
    robots_dir), its default robot and waypoint bound, one SQP solver, the model (for a "model" warm start)."""

    settings: Settings
    robots: RobotRegistry
    solver: SqpSolver
    predictor: IntervalPredictor | None


def _local(items: list[Any]) -> tuple[_Local | None, int]:
    """The `_Local` for planning `items` (request objects), and 0; or None and exit status 2 (1 for a robots_dir
    profile that does not load) after a one-line error."""
    from trajplan.core.sqp import SqpSolver

    settings = _settings()
    if settings is None:
        return None, 2
    predictor, status = _predictor_for(items, settings)
    if status:
        return None, status
    robots, status = _registry(settings)
    if robots is None:
        return None, status
    return _Local(settings, robots, SqpSolver(), predictor), 0


def _plan(path: str) -> int:
    data, status = _read_json(path)
    if status:
        return status
    local, status = _local(data if isinstance(data, list) else [data])
    if local is None:
        return status
    if isinstance(data, list):
        json.dump([_plan_one(local, item) for item in data], sys.stdout)
        sys.stdout.write("\n")
        return 0
    outcome = _plan_one(local, data)
    if "error" in outcome:
        return _invalid(outcome["error"])
    json.dump(outcome, sys.stdout)
    sys.stdout.write("\n")
    return 0


def _predictor_for(items: list[Any], settings: Settings) -> tuple[IntervalPredictor | None, int]:
    """The model `serve` would load (TRAJPLAN_MODEL_DIR, else the installed store) when a request asks for the
    "model" warm start, else None; and 0, or exit status 2 after a one-line error."""
    if not any(isinstance(item, dict) and item.get("warm_start") == "model" for item in items):
        return None, 0
    from trajplan.runtime.service import load_configured_model

    try:
        return load_configured_model(settings), 0
    except TrajplanError as exc:
        print(f"trajplan: cannot load the warm-start model: {exc.message}", file=sys.stderr)
        return None, 2


def _front(path: str) -> int:
    """`trajplan front FILE`: the front response of one front request object, planned here one weight after
    the other (the model's starts, when asked for, one at a time); the weights share the default sample cap."""
    data, status = _read_json(path)
    if status:
        return status
    local, status = _local([data])
    if local is None:
        return status

    from trajplan.api.schemas import parse_front_request
    from trajplan.core.front import front_response

    try:
        call = parse_front_request(data).front_call()
        call.options.check(math.inf)  # no deadline here: timeout_ms is not enforced
        begin = time.perf_counter()
        problems = call.problems(
            local.robots, default_robot=local.settings.default_robot, max_waypoints=local.settings.max_waypoints
        )
        ik_ms = (time.perf_counter() - begin) * 1e3 if call.path.poses is not None else None
        cap = local.settings.max_samples // len(problems)
        plans = [_planned(local, call.options, p, cap, ik_ms) for p in problems]
    except TrajplanError as exc:
        return _invalid(exc.body())
    json.dump(front_response([p.jerk_weight for p in problems], plans), sys.stdout)
    sys.stdout.write("\n")
    return 0


def _plan_one(local: _Local, data: Any) -> dict[str, Any]:
    """One request's response dict, or {"error": ...}; samples stay under the settings' cap. A request for the
    "model" warm start is started from the model's prediction, as `serve` would."""
    from trajplan.api.schemas import parse_request

    try:
        call = parse_request(data).plan_call()
        call.options.check(math.inf)  # no deadline here: timeout_ms is not enforced
        begin = time.perf_counter()
        problem = call.problem(
            local.robots, default_robot=local.settings.default_robot, max_waypoints=local.settings.max_waypoints
        )
        ik_ms = (time.perf_counter() - begin) * 1e3 if call.path.poses is not None else None
        return _planned(local, call.options, problem, local.settings.max_samples, ik_ms)
    except TrajplanError as exc:
        return {"error": exc.body()}


def _planned(
    local: _Local, options: RequestOptions, problem: PlanProblem, max_samples: int, ik_ms: float | None = None
) -> dict[str, Any]:
    """The response dict of `problem` planned with `options` (the "model" warm start from the model, as `serve`
    starts it), samples within `max_samples` values; with poses, the joint waypoints inverse kinematics found
    (in `ik_ms` [ms]). Raises TrajplanError."""
    from trajplan.core.planner import plan
    from trajplan.runtime.service import capped_samples, chosen_start, completed

    rate, predictor = options.sample_rate_hz, local.predictor
    if rate is not None:
        problem.check_sample_budget(rate, max_samples)
    # "auto" means the model only where one is loaded: a request that asks for "model" loads it (seconds)
    choice = chosen_start(options.warm_start, predictor, problem, local.settings.auto_model_min_waypoints,
                          options.refine)
    intervals, inference_ms, note = (
        _model_start(predictor, problem, options.refine) if choice == "model" else (None, 0.0, None)
    )
    result = plan(
        problem, local.solver, initial_intervals=intervals, warm_start="model", inference_ms=inference_ms,
        model_version=predictor.version if predictor is not None and intervals is not None else None,
        refine=options.refine, knots_per_interval=options.knots_per_interval,
        sample_rate_hz=rate, include_samples=False,  # sampled below, within max_samples
    )
    completed(result, problem, from_model=intervals is not None, note=note, ik_ms=ik_ms)
    if rate is not None:
        result.samples = capped_samples(
            result, rate, max_samples, sample_format=options.samples_shape,
            joint_names=local.robots.load(problem.robot).joint_names,
        )
    return result.to_dict()


def _model_start(
    predictor: IntervalPredictor | None, problem: PlanProblem, refine: bool
) -> tuple[Any, float, str | None]:
    """`predictor`'s initial intervals (I − 1,) [s] for `problem` (None: the heuristic start), the inference
    time [ms] and why there are none (the response's `warm_start_note`), as `serve` starts a "model" request."""
    from trajplan.runtime.service import UNUSABLE_MODEL_NOTE, model_refusal

    refusal = model_refusal(predictor, problem, refine)
    if predictor is None or refusal is not None:
        return None, 0.0, refusal
    begin = time.perf_counter()
    (intervals,) = predictor.predict([problem])
    inference_ms = (time.perf_counter() - begin) * 1e3
    return intervals, inference_ms, None if intervals is not None else UNUSABLE_MODEL_NOTE


if __name__ == "__main__":
    raise SystemExit(main())
