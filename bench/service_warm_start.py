"""The learned start against the heuristic start through `trajplan serve` (a script, not a test):

    python bench/service_warm_start.py [--cases 24] [--lengths 6,12,24,48] [--rounds 2] [--roll-step 0]

Starts `trajplan serve` on free ports (settings from TRAJPLAN_* variables as usual: TRAJPLAN_MODEL_DIR names
another store) and sends seeded tool paths (sampled as the dataset samples them; λ uniform in [0, 0.95), every
third case with lowered limits) sequentially over one keep-alive connection, each with `warm_start` "heuristic"
and "model", interleaved, `--rounds` times; the last round is timed. Prints, per path length, the median speed-up
of the model start (the heuristic's time over the model's, per case) by the server's `timings_ms.total` and by
the client's clock, the median SQP iterations of each, how often the model's start was used, and the median
objective difference; then the same over every case. `warm_start` omitted ("auto") is timed too, so the table
shows which start it took.
"""

from __future__ import annotations

import argparse
import os
import socket
import sys
import time
from typing import Any

import httpx
import numpy as np
from trajplan.core.robot import DEFAULT_ROBOT, load_profile
from trajplan.learn.dataset import tool_path

sys.path.insert(0, os.path.dirname(__file__))
from service_latency import NODELAY, served  # noqa: E402

STARTS = ("heuristic", "model", "auto")


def _bodies(n_waypoints: int, cases: int, roll_step: float) -> list[dict[str, Any]]:
    profile = load_profile(DEFAULT_ROBOT)
    rng = np.random.default_rng(900 + n_waypoints)
    bodies = []
    for case in range(cases):
        path, _ = tool_path(profile, rng, n_waypoints, roll_step)
        body: dict[str, Any] = {"waypoints": path.round(9).tolist(), "jerk_weight": float(rng.uniform(0, 0.95))}
        if case % 3 == 2:
            factor = float(rng.uniform(0.5, 0.9))
            body["limits"] = {"velocity": (profile.limits.velocity * factor).tolist(),
                              "acceleration": (profile.limits.acceleration * factor).tolist()}
        bodies.append(body)
    return bodies


def _send(client: httpx.Client, body: dict[str, Any], start: str) -> tuple[float, dict[str, Any]] | None:
    request = body if start == "auto" else body | {"warm_start": start}
    began = time.perf_counter()
    response = client.post("/plan", json=request)
    elapsed = (time.perf_counter() - began) * 1e3
    return (elapsed, response.json()) if response.status_code == 200 else None


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", type=int, default=24, help="per path length")
    parser.add_argument("--lengths", default="6,12,24,48")
    parser.add_argument("--roll-step", type=float, default=0.0,
                        help="the last joint (the tool's roll) walks as in `generate --roll-step` (0: IK holds it)")
    parser.add_argument("--rounds", type=int, default=2,
                        help="each case is sent this often per start; the last is timed")
    args = parser.parse_args()
    with served() as url:
        if url is None:
            print("server did not start", file=sys.stderr)
            return 1
        transport = httpx.HTTPTransport(socket_options=NODELAY)
        with httpx.Client(base_url=url, timeout=60, transport=transport) as client:
            while client.get("/readyz").status_code != 200:
                time.sleep(0.2)
            print("| I | speed-up, server total | speed-up, client clock | iterations h / m | model start used "
                  "| auto took | objective m/h − 1 (median) |")
            print("|---|---|---|---|---|---|---|")
            everything: list[list[float]] = []
            for n_waypoints in (int(x) for x in args.lengths.split(",")):
                rows = _length_rows(client, _bodies(n_waypoints, args.cases, args.roll_step), args.rounds)
                everything += rows
                _print_row(str(n_waypoints), rows)
            _print_row("all", everything)
        return 0


def _length_rows(client: httpx.Client, bodies: list[dict[str, Any]], rounds: int) -> list[list[float]]:
    """Per case: server total and client time of each start, iterations, whether the model's start was used,
    whether auto took the model's, and the model plan's objective over the heuristic's."""
    rows = []
    for body in bodies:
        answers: dict[str, tuple[float, dict[str, Any]]] = {}
        for _ in range(rounds):
            for start in STARTS:
                answer = _send(client, body, start)
                if answer is not None:
                    answers[start] = answer
        if set(answers) != set(STARTS):
            continue  # a path no start can plan (it leaves a position range): the same refusal for every start
        (h_ms, h), (m_ms, m), (_, auto) = answers["heuristic"], answers["model"], answers["auto"]
        rows.append([
            h["timings_ms"]["total"], m["timings_ms"]["total"], h_ms, m_ms, h["iterations"], m["iterations"],
            float(m["warm_start"] == "model"), float(auto["warm_start"] == "model"),
            m["objective"] / h["objective"] - 1,
        ])
    return rows


def _print_row(label: str, rows: list[list[float]]) -> None:
    a = np.array(rows)
    print(f"| {label} | {np.median(a[:, 0] / a[:, 1]):.2f}× | {np.median(a[:, 2] / a[:, 3]):.2f}× | "
          f"{np.median(a[:, 4]):.0f} / {np.median(a[:, 5]):.0f} | {a[:, 6].mean():.0%} | "
          f"model in {a[:, 7].mean():.0%} | {100 * np.median(a[:, 8]):+.3f} % (n={len(a)}) |", flush=True)


if __name__ == "__main__":
    socket.setdefaulttimeout(60)
    sys.exit(main())
