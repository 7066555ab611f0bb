"""PNG plots of a run (matplotlib, Agg backend, imported only when a plot is written)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from loadtest.runner import Outcome


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_run(outcomes: Sequence[Outcome], summary: dict[str, Any], path: Path, title: str) -> Path:
    """Latency [ms] against intended send time (errors marked) beside the latency distribution."""
    plt = _pyplot()
    fig, (over_time, dist) = plt.subplots(1, 2, figsize=(12, 4.5))
    ok = [o for o in outcomes if o.ok]
    bad = [o for o in outcomes if not o.ok]
    over_time.scatter([o.intended_s for o in ok], [o.latency_s * 1e3 for o in ok], s=4, label="ok")
    if bad:
        over_time.scatter(
            [o.intended_s for o in bad],
            [o.latency_s * 1e3 for o in bad],
            s=8,
            c="red",
            marker="x",
            label=f"error ({len(bad)})",
        )
    over_time.set_xlabel("intended send time [s]")
    over_time.set_ylabel("latency from intended send [ms]")
    over_time.legend(loc="upper left")
    latency = summary["latency_ms"]
    if ok:
        dist.hist([o.latency_s * 1e3 for o in ok], bins=50)
        for name, style in (("p50", ":"), ("p90", "--"), ("p99", "-")):
            dist.axvline(latency[name], color="black", linestyle=style, label=f"{name} {latency[name]:.1f} ms")
        dist.legend()
    dist.set_xlabel("latency [ms]")
    dist.set_ylabel("requests")
    fig.suptitle(
        f"{title}: {summary['offered_rps']:g} req/s offered, {summary['throughput_rps']:.1f} ok/s, "
        f"{summary['errors']} errors"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_steps(steps: Sequence[dict[str, Any]], p99_bound_ms: float, path: Path, title: str) -> Path:
    """p99 latency and throughput against offered rate for a step (find-max) run."""
    plt = _pyplot()
    ordered = sorted(steps, key=lambda s: s["offered_rps"])
    rates = [s["offered_rps"] for s in ordered]
    fig, (lat, thr) = plt.subplots(1, 2, figsize=(12, 4.5))
    for name, style in (("p99", "o-"), ("p50", "o:")):
        values = [s["latency_ms"][name] for s in ordered]
        lat.plot(rates, [float("nan") if v is None else v for v in values], style, label=name)
    lat.axhline(p99_bound_ms, color="red", linestyle="--", label=f"bound {p99_bound_ms:g} ms")
    lat.set_yscale("log")
    lat.set_xlabel("offered rate [req/s]")
    lat.set_ylabel("latency [ms]")
    lat.legend()
    thr.plot(rates, [s["throughput_rps"] for s in ordered], "o-", label="ok/s")
    thr.plot(rates, rates, color="gray", linestyle=":", label="offered")
    thr.set_xlabel("offered rate [req/s]")
    thr.set_ylabel("throughput [req/s]")
    thr.legend()
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
