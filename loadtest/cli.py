"""`trajplan loadtest` (alias `python -m loadtest`): open-loop load against a trajplan server over REST or gRPC.

One run:   trajplan loadtest --target 127.0.0.1:8000 --protocol rest --rate 50 --duration 10 --out runs/lt
Find max:  trajplan loadtest --target 127.0.0.1:8000 --protocol rest --rate 20 --duration 10 --out runs/lt \\
             --find-max --rate-step 20 --max-rate 400 --p99-ms 100 --waypoints 12

Writes OUT/summary.json (`sent`, `ok`, `errors`, `throughput_rps`, `latency_ms` {p50, p90, p99, max}, how late
the client itself sent: `schedule_lag_ms` {p50, p99, max}, `sent_late`, `behind_schedule`, ...) and
OUT/latency.png; with --find-max also OUT/steps.png, the steps in summary.json's `steps`, the highest rate
held (p99 ≤ --p99-ms and no errors) in `max_rate_held`, and the top-level fields taken from that step.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from loadtest.clients import GrpcSender, RestSender
from loadtest.runner import LATE_MS, Outcome, passes, request_count, run_open_loop, summarize
from loadtest.workload import make_requests

MAX_STEPS = 40
CASE_POOL = 512


def build_parser(prog: str = "python -m loadtest") -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=prog, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--target", required=True, help="http://host:port, host:port (REST) or host:port (gRPC)")
    parser.add_argument("--protocol", choices=("rest", "grpc"), default="rest")
    parser.add_argument("--rate", type=float, required=True, help="offered rate [req/s] (start rate with --find-max)")
    parser.add_argument("--duration", type=float, required=True, help="seconds of load per run or step")
    parser.add_argument("--out", type=Path, required=True, help="folder for summary.json and the PNGs")
    _add_workload_arguments(parser)
    parser.add_argument("--timeout-s", type=float, default=10.0, help="per-request cut-off [s]")
    parser.add_argument(
        "--connections",
        type=int,
        default=64,
        help="REST: most open HTTP connections; gRPC: number of channels (at most 16 used)",
    )
    parser.add_argument(
        "--max-in-flight",
        type=int,
        default=1024,
        help="outstanding requests beyond this count as client_overflow errors",
    )
    parser.add_argument(
        "--late-ms",
        type=float,
        default=LATE_MS,
        help="a request sent this much past its intended time is late; a run whose schedule lag p99 exceeds it "
        "is flagged behind_schedule (its latencies include the client's own delay)",
    )
    parser.add_argument("--warmup", type=int, default=5, help="requests sent one by one before measuring, not counted")
    _add_find_max_arguments(parser)
    return parser


def _add_workload_arguments(parser: argparse.ArgumentParser) -> None:
    """The requests sent: path lengths, robot, seed."""
    parser.add_argument(
        "--waypoints",
        type=int,
        default=None,
        help="fixed path length; default: 6..24 waypoints, 12 most common",
    )
    parser.add_argument(
        "--waypoint-range",
        type=_length_range,
        default=None,
        help="LOW,HIGH: path lengths uniform in LOW..HIGH (e.g. 2,64) instead of the default mix",
    )
    parser.add_argument("--robot", default="kinova_gen3_6dof")
    parser.add_argument("--seed", type=int, default=0)


def _add_find_max_arguments(parser: argparse.ArgumentParser) -> None:
    """--find-max and how it steps the rate."""
    parser.add_argument(
        "--find-max",
        "--step",
        dest="find_max",
        action="store_true",
        help="step the rate up to find the highest rate held with p99 ≤ --p99-ms, no errors",
    )
    parser.add_argument("--p99-ms", type=float, default=100.0)
    parser.add_argument("--rate-step", type=float, default=None, help="rate increment per step (default --rate)")
    parser.add_argument("--max-rate", type=float, default=1000.0)
    parser.add_argument(
        "--refine",
        type=int,
        default=2,
        help="bisection steps between the last rate held and the first one missed",
    )
    parser.add_argument("--pause-s", type=float, default=2.0, help="idle time between steps, to drain queues")


def make_sender(args: argparse.Namespace, requests: list[dict[str, Any]]) -> RestSender | GrpcSender:
    if args.protocol == "rest":
        return RestSender(args.target, requests, connections=args.connections, timeout_s=args.timeout_s)
    return GrpcSender(args.target, requests, channels=min(args.connections, 16), timeout_s=args.timeout_s)


def _line(summary: dict[str, Any]) -> str:
    """One stdout line per run; a second, a warning, when the client fell behind its schedule."""
    latency, lag = summary["latency_ms"], summary["schedule_lag_ms"]

    def ms(value: float | None) -> str:
        return "-" if value is None else f"{value:.1f}"

    kinds = ", ".join(f"{k}: {v}" for k, v in summary["error_kinds"].items())
    line = (
        f"rate {summary['offered_rps']:g}/s: sent {summary['sent']} ok {summary['ok']} "
        f"errors {summary['errors']}{f' ({kinds})' if kinds else ''}; {summary['throughput_rps']:.1f} ok/s; "
        f"latency ms p50 {ms(latency['p50'])} p90 {ms(latency['p90'])} p99 {ms(latency['p99'])} "
        f"max {ms(latency['max'])}; schedule lag ms p99 {ms(lag['p99'])} max {ms(lag['max'])}"
    )
    if summary["behind_schedule"]:
        waits = summary.get("client", {}).get("connection_waits", 0)
        cause = f"; {waits} requests waited for a free connection (--connections)" if waits else ""
        line += (
            f"\nWARNING: the load generator fell behind its schedule: {summary['sent_late']} of {summary['sent']} "
            f"requests left more than {summary['late_ms']:g} ms late (schedule lag p99 {ms(lag['p99'])} ms, max "
            f"{ms(lag['max'])} ms){cause}. Latencies count from the intended send time, so they include that delay, "
            "and the server saw less than the offered load on schedule: the rate is not counted as held."
        )
    return line


def _stats(send: Any) -> dict[str, int]:
    stats = getattr(send, "stats", None)
    return dict(stats()) if stats is not None else {}


def _client_delta(before: dict[str, int], after: dict[str, int]) -> dict[str, int]:
    """The sender's counters over one run (the cap and channel counts as they are)."""
    counted = ("connections_made", "connection_waits")
    return {k: v - before.get(k, 0) if k in counted else v for k, v in after.items()}


def _lengths_label(args: argparse.Namespace) -> int | str:
    if args.waypoints is not None:
        return int(args.waypoints)
    if args.waypoint_range is not None:
        return f"{args.waypoint_range[0]}..{args.waypoint_range[1]} (uniform)"
    return "6..24 (mode 12)"


def _length_range(text: str) -> tuple[int, int]:
    low, high = (int(part) for part in text.split(","))
    if not 2 <= low <= high:
        raise argparse.ArgumentTypeError(f"need 2 <= LOW <= HIGH, got {text}")
    return low, high


Run = tuple[dict[str, Any], list[Outcome]]  # one rate step: its summary and its outcomes


async def _run(args: argparse.Namespace) -> dict[str, Any]:
    """Warm up, run one rate (or, with --find-max, the rate steps), plot; the summary.json content."""
    count = request_count(args.rate, args.duration)
    requests = make_requests(
        min(count, CASE_POOL) if not args.find_max else CASE_POOL,
        seed=args.seed,
        waypoints=args.waypoints,
        robot=args.robot,
        length_range=args.waypoint_range,
    )
    args.out.mkdir(parents=True, exist_ok=True)
    async with make_sender(args, requests) as send:
        await _warm_up(send, args, len(requests))
        if args.find_max:
            search = await _find_max(send, args)
            summary, outcomes = search.best or (search.steps[0], search.last_outcomes)
        else:
            summary, outcomes = await _step(send, args, args.rate)
    result: dict[str, Any] = {
        "target": args.target,
        "protocol": args.protocol,
        "duration_s": args.duration,
        "waypoints": _lengths_label(args),
        "seed": args.seed,
        **{k: v for k, v in summary.items() if k != "passed"},
    }
    from loadtest.plot import plot_run, plot_steps

    title = f"trajplan {args.protocol} load"
    plot_run(outcomes, summary, args.out / "latency.png", title)
    if args.find_max:
        result.update(
            mode="find-max",
            p99_bound_ms=args.p99_ms,
            max_rate_held=search.held if search.best is not None else None,
            steps=search.steps,
        )
        plot_steps(search.steps, args.p99_ms, args.out / "steps.png", f"{title}: rate steps")
    return result


async def _warm_up(send: Any, args: argparse.Namespace, n_requests: int) -> None:
    """--warmup requests, the last ones of the pool, one at a time: keeps a cold start out of the measurement
    (--warmup 0 measures it). Raises RuntimeError when one fails."""
    for i in range(args.warmup):
        try:
            ok, status, _ = await asyncio.wait_for(send(n_requests - 1 - i), timeout=max(args.timeout_s, 30.0))
        except Exception as exc:
            raise RuntimeError(f"warm-up request to {args.target} failed: {exc!r}") from exc
        if not ok:
            raise RuntimeError(f"warm-up request to {args.target} answered {status}")


async def _step(send: Any, args: argparse.Namespace, rate: float) -> Run:
    """One open-loop run at `rate` [1/s] for --duration s, summarised (with the sender's counters and whether
    it held the bound) and printed."""
    before = _stats(send)
    outcomes = await run_open_loop(
        send,
        request_count(rate, args.duration),
        rate,
        timeout_s=args.timeout_s,
        max_in_flight=args.max_in_flight,
    )
    summary = summarize(outcomes, rate, args.late_ms)
    summary["client"] = _client_delta(before, _stats(send))
    summary["passed"] = passes(summary, args.p99_ms)
    print(_line(summary), flush=True)
    return summary, outcomes


@dataclass
class Search:
    """The rate steps of --find-max: every step's summary, the highest rate held and its run (None: none held),
    and the outcomes of the last step run."""

    steps: list[dict[str, Any]] = field(default_factory=list)
    held: float | None = None
    best: Run | None = None
    last_outcomes: list[Outcome] = field(default_factory=list)

    def record(self, rate: float, run: Run) -> bool:
        """Add a step; True when it held."""
        self.steps.append(run[0])
        self.last_outcomes = run[1]
        if run[0]["passed"]:
            self.held, self.best = rate, run
        return bool(run[0]["passed"])


async def _find_max(send: Any, args: argparse.Namespace) -> Search:
    """Raise the rate by --rate-step from --rate until a step misses the bound (or --max-rate, MAX_STEPS), then
    bisect between the last rate held and the one missed, --refine times at most."""
    search = Search()
    increment = args.rate_step or args.rate
    missed = None
    rate = args.rate
    while rate <= args.max_rate and len(search.steps) < MAX_STEPS:
        if not search.record(rate, await _step(send, args, rate)):
            missed = rate
            break
        rate += increment
        await asyncio.sleep(args.pause_s)
    for _ in range(args.refine if missed is not None and search.held is not None else 0):
        await asyncio.sleep(args.pause_s)
        assert search.held is not None and missed is not None
        mid = round((search.held + missed) / 2, 1)
        if mid in (search.held, missed):
            break
        if not search.record(mid, await _step(send, args, mid)):
            missed = mid
    return search


def main(argv: list[str] | None = None, prog: str = "python -m loadtest") -> int:
    args = build_parser(prog).parse_args(argv)
    try:
        request_count(args.rate, args.duration)
        if args.find_max and args.max_rate < args.rate:
            raise ValueError("--max-rate is below --rate")
        result = asyncio.run(_run(args))
    except (ValueError, RuntimeError, ImportError) as exc:
        print(f"loadtest: {exc}", file=sys.stderr)
        return 2
    (args.out / "summary.json").write_text(json.dumps(result, indent=2) + "\n")
    if args.find_max:
        print(f"highest rate held with p99 <= {args.p99_ms:g} ms and no errors: {result['max_rate_held']}")
    print(f"summary: {args.out / 'summary.json'}")
    return 0
