"""Dataset generation: time-jerk optimal trajectories through sampled Cartesian paths, in resumable shards.

What one trajectory is (all draws from `numpy.random.default_rng([seed, index])`, so trajectory `index` is the
same whichever worker makes it and however often generation is restarted):

1. **split**: train / validation / test with probability 0.7 / 0.2 / 0.1 (the paper's 70 / 20 / 10 %).
2. **length** I (waypoints), the explicit mix `LENGTH_MIX`: 60 % on the evaluation lengths 6, 12, 24, 48
   (15 % each), 40 % uniform over 6..48, so every length is seen and the benchmarked ones densely.
3. **motion size**, `MOTION_MIX`, the Cartesian distance between consecutive waypoints: `fine` 2–6 cm (25 %,
   e.g. insertion or inspection), `medium` 6–20 cm (50 %, pick-and-place via points), `large` 20–45 cm (25 %,
   transfer moves). Per segment the distance is uniform within the class's range.
4. **path**: the first waypoint uniform in the reachable workspace (`in_workspace`: 0.10–0.85 m from the
   shoulder, above z = 5 cm, outside a 12 cm radius around the base axis; the Gen3 reaches 0.89 m from its
   shoulder), its joint values by IK from a random configuration. Each next waypoint moves by the segment's
   distance in a direction that keeps momentum (d ← normalise(d + 0.8·g), g ~ N(0, I₃)), as a tool path does;
   joint values by IK seeded with the previous waypoint's (damped least squares, limits kept 0.02 rad inside), a
   candidate is refused if it leaves the workspace, IK fails or a joint jumps more than 1.5 rad. A path that
   gets stuck is redrawn (counted in `attempts`). IK to a tool position never turns the last joint (the tool's
   roll): with `roll_step` (gen3_v3 on) it walks by N(0, s²) per waypoint, s ~ U(0, roll_step) per path, since
   requests do turn it and a model trained without it sees features far outside its data there.
5. **jerk weight** λ ~ U[0, 1); **limits**: with probability 0.5 the profile's, otherwise per kind (velocity,
   acceleration, jerk) a common factor log-uniform in [0.5, 1.5] times a per-joint factor log-uniform in
   [0.9, 1.1] (requests may override limits; the model is conditioned on them).
6. **ground truth**: `trajplan.core.planner.plan` (the SQP with `settings.solver`) from the heuristic start and from
   `n_perturbed` perturbed copies of it (intervals × exp(σ·N(0, 1))); the lowest objective among the results
   verified feasible (Bézier-hull check `evaluate(...).within_limits` and the dense check
   `core.feasibility.dense_limit_ratios` ≤ 1 + 1e-6) is kept. A path with no feasible result is redrawn.

Storage: `<data_dir>/settings.json` (fixed at the first run; a restart with other settings is refused),
`shards/shard_<n>.npz` written atomically (temporary file + rename) so a killed run resumes by making only the
missing shards, and `manifest.json` (seed, counts, solver settings, code version, content hash) once complete.
"""

from __future__ import annotations

import hashlib
import json
import math
import multiprocessing as mp
import os
import subprocess
import time
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from trajplan.core.evaluate import evaluate
from trajplan.core.feasibility import dense_limit_ratios
from trajplan.core.planner import plan
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import DEFAULT_ROBOT, IK_LIMIT_MARGIN, RobotProfile, load_profile
from trajplan.core.sqp import SolverSettings, SqpSolver
from trajplan.core.warm_start import heuristic_start
from trajplan.errors import TrajplanError

SPLITS = ("train", "val", "test")
SPLIT_PROBABILITIES = (0.7, 0.2, 0.1)
EVAL_LENGTHS = (6, 12, 24, 48)
MIN_LENGTH, MAX_LENGTH = 6, 48
# (probability, lengths): one entry is drawn, then a length uniformly within it.
LENGTH_MIX: tuple[tuple[float, tuple[int, ...]], ...] = tuple(
    [(0.15, (n,)) for n in EVAL_LENGTHS] + [(0.40, tuple(range(MIN_LENGTH, MAX_LENGTH + 1)))]
)
# name: (probability, min step [m], max step [m]) of the Cartesian distance between consecutive waypoints.
MOTION_MIX: dict[str, tuple[float, float, float]] = {
    "fine": (0.25, 0.02, 0.06),
    "medium": (0.50, 0.06, 0.20),
    "large": (0.25, 0.20, 0.45),
}
MOTIONS = tuple(MOTION_MIX)
SHOULDER = np.array([0.0, 0.0, 0.285])  # Gen3 joint 2 at the home pose [m]
MAX_JOINT_STEP = 1.5  # [rad] between consecutive waypoints
FEASIBILITY_TOLERANCE = 1e-6
_MAX_ATTEMPTS = 50

_STORED_ARRAYS = (
    "lengths", "index", "split", "motion", "attempts", "waypoints", "intervals", "coefficients", "jerk_weight",
    "limits", "duration", "jerk", "objective", "optimal", "iterations", "heuristic_objective",
    "heuristic_sqp_ms", "heuristic_iterations", "generation_ms",
)
# Timing fields differ between runs; the content hash covers the rest.
_TIMING_ARRAYS = ("heuristic_sqp_ms", "generation_ms")
HASH_DECIMALS = 6


def ground_truth_solver(**changes: Any) -> dict[str, Any]:
    """The SQP settings that make a dataset's ground truth: the defaults, but converged fully (no stall stop), and
    QPs condensed only up to 100 variables, 64 with free knot positions, as when the datasets were made (the
    defaults, 200 each, since sessions 15 and 14). A path whose one-span plan leaves a position
    range is retried on more spans, and that retry's engine is part of what a dataset is. No banded QP
    (`banded_from` 0): it takes one-span splines of more than 200 spans, longer than any stored dataset's paths (at
    most 128 waypoints), so it would change none of their plans, but a dataset's settings name its engine. Retries
    keep their knot positions as QP variables (`alternate_from` 0), as when the datasets were made; and with no
    banded QP no banded step's span curve either (`shrink_curve_up_to` 0)."""
    return asdict(
        SolverSettings(
            **{
                "stall_tolerance": None, "condense_below": 100, "condense_free_below": 64, "banded_from": 0,
                "alternate_from": 0, "shrink_curve_up_to": 0, **changes,
            }
        )
    )


# The value each solver option added since datasets were first stored had before it existed (None: no slow-phase
# stall; 0: no banded reduced Hessian, no banded QP, no alternation, no banded span curve), so that a stored
# dataset's settings still match when it is continued.
_SOLVER_BEFORE_ITS_OPTIONS: dict[str, Any] = {
    "stall_tolerance": None, "reduced_hessian_up_to": 0, "banded_from": 0, "alternate_from": 0,
    "shrink_curve_up_to": 0,
}


@dataclass(frozen=True)
class GenerationSettings:
    """Everything that determines the dataset (and `shard_size`, which determines the files)."""

    robot: str = DEFAULT_ROBOT  # the core's shipped default: datasets are made offline, without the settings
    seed: int = 0
    count: int = 20_000
    shard_size: int = 50
    n_perturbed: int = 2
    perturb_sigma: float = 0.35
    default_limits_probability: float = 0.5
    lengths: tuple[int, ...] | None = None  # replaces LENGTH_MIX by a uniform choice (small pilots, tests)
    # [rad] the last joint (the tool's roll, which IK to a tool position never turns) walks from waypoint to
    # waypoint by N(0, s²), s ~ U(0, roll_step) per path; 0 (gen3_v1, gen3_v2): it stays where IK left it
    roll_step: float = 0.0
    # the ground truth converges fully: no early stall (`SolverSettings.stall_tolerance`)
    solver: dict[str, Any] = field(default_factory=ground_truth_solver)

    @property
    def n_shards(self) -> int:
        return math.ceil(self.count / self.shard_size)

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["lengths"] = list(self.lengths) if self.lengths is not None else None
        out["length_mix"] = [[p, list(lengths)] for p, lengths in LENGTH_MIX]
        out["motion_mix"] = {k: list(v) for k, v in MOTION_MIX.items()}
        out["split_probabilities"] = list(SPLIT_PROBABILITIES)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> GenerationSettings:
        keys = {"robot", "seed", "count", "shard_size", "n_perturbed", "perturb_sigma",
                "default_limits_probability", "solver", "lengths", "roll_step"}
        values = {k: v for k, v in data.items() if k in keys}
        if "solver" in values:  # settings stored before a solver option existed ran with its value then
            values["solver"] = {**_SOLVER_BEFORE_ITS_OPTIONS, **values["solver"]}
        if values.get("lengths") is not None:
            values["lengths"] = tuple(values["lengths"])
        return cls(**values)


# ----------------------------------------------------------------------------------------------- sampling


def in_workspace(point: np.ndarray) -> bool:
    """Whether a tool position (3,) [m] lies in the sampled part of the Gen3's reachable space."""
    reach = float(np.linalg.norm(point - SHOULDER))
    return 0.10 <= reach <= 0.85 and point[2] >= 0.05 and float(np.hypot(point[0], point[1])) >= 0.12


def _random_configuration(profile: RobotProfile, rng: np.random.Generator) -> np.ndarray:
    lower = np.where(profile.limits.bounded, profile.limits.position_lower, -np.pi)
    upper = np.where(profile.limits.bounded, profile.limits.position_upper, np.pi)
    return rng.uniform(lower, upper)


def _unit(rng: np.random.Generator) -> np.ndarray:
    vector = rng.normal(size=3)
    return vector / np.linalg.norm(vector)


def tool_path(
    profile: RobotProfile, rng: np.random.Generator, length: int, roll_step: float = 0.0
) -> tuple[np.ndarray, str]:
    """A sampled tool path (length, K) [rad] and its motion, drawn from the dataset's mix of motion sizes; a
    motion whose sampling got stuck is drawn again. `roll_step`: as `GenerationSettings.roll_step`."""
    while True:
        motion = str(rng.choice(MOTIONS, p=[MOTION_MIX[m][0] for m in MOTIONS]))
        path = sample_path(profile, rng, length, motion, roll_step)
        if path is not None:
            return path, motion


def sample_path(
    profile: RobotProfile, rng: np.random.Generator, length: int, motion: str, roll_step: float = 0.0
) -> np.ndarray | None:
    """Joint values (length, K) [rad] of a sampled tool path (module docstring, item 4), or None if stuck; with
    `roll_step` the last joint rolls (`GenerationSettings.roll_step`)."""
    _, low, high = MOTION_MIX[motion]
    start = None
    for _ in range(20):
        point = rng.uniform([-0.85, -0.85, 0.05], [0.85, 0.85, 1.135])
        if not in_workspace(point):
            continue
        start = profile.inverse_kinematics(point, _random_configuration(profile, rng))
        if start is not None:
            break
    if start is None:
        return None
    joints = [start]
    position = profile.forward_kinematics(start).translation.copy()
    direction = _unit(rng)
    while len(joints) < length:
        for _ in range(20):
            candidate_direction = direction + 0.8 * rng.normal(size=3)
            candidate_direction /= np.linalg.norm(candidate_direction)
            target = position + rng.uniform(low, high) * candidate_direction
            if not in_workspace(target):
                direction = _unit(rng)
                continue
            solution = profile.inverse_kinematics(target, joints[-1])
            if solution is None or np.max(np.abs(solution - joints[-1])) > MAX_JOINT_STEP:
                continue
            joints.append(solution)
            position, direction = target, candidate_direction
            break
        else:
            return None
    path = np.array(joints)
    if roll_step > 0:
        path[:, -1] = _rolled(profile, rng, path[0, -1], length, roll_step)
    return path


def _rolled(profile: RobotProfile, rng: np.random.Generator, first: float, length: int, roll_step: float) -> np.ndarray:
    """The last joint's values (length,) [rad] on a random walk from `first`: steps N(0, s²), s ~ U(0, roll_step),
    each at most MAX_JOINT_STEP; kept IK_LIMIT_MARGIN inside its range where the joint is bounded, as IK keeps
    the others."""
    scale = rng.uniform(0.0, roll_step)
    steps = np.clip(rng.normal(scale=scale, size=length - 1), -MAX_JOINT_STEP, MAX_JOINT_STEP)
    walk = first + np.concatenate([[0.0], np.cumsum(steps)])
    limits, last = profile.limits, profile.dof - 1
    if limits.bounded[last]:
        margin = IK_LIMIT_MARGIN
        walk = np.clip(walk, limits.position_lower[last] + margin, limits.position_upper[last] - margin)
    return walk


def _draw_mix(rng: np.random.Generator, lengths: tuple[int, ...] | None) -> tuple[int, int, int]:
    """(split id, length, motion id) of one trajectory."""
    split = int(np.searchsorted(np.cumsum(SPLIT_PROBABILITIES), rng.random(), side="right"))
    entry = rng.choice(len(LENGTH_MIX), p=[p for p, _ in LENGTH_MIX])
    length = int(rng.choice(lengths if lengths else LENGTH_MIX[entry][1]))
    motion = int(rng.choice(len(MOTIONS), p=[MOTION_MIX[m][0] for m in MOTIONS]))
    return min(split, len(SPLITS) - 1), length, motion


def _draw_limits(
    profile: RobotProfile, rng: np.random.Generator, default_probability: float
) -> dict[str, list[float]] | None:
    if rng.random() < default_probability:
        return None
    dof = profile.dof
    out = {}
    for name in ("velocity", "acceleration", "jerk"):
        common = math.exp(rng.uniform(math.log(0.5), math.log(1.5)))
        joint = np.exp(rng.uniform(math.log(0.9), math.log(1.1), size=dof))
        out[name] = (getattr(profile.limits, name) * common * joint).tolist()
    return out


# ---------------------------------------------------------------------------------------- ground truth


def verified_feasible(problem: PlanProblem, intervals: np.ndarray) -> bool:
    """Hull check and dense check of the trajectory with these intervals (I − 1,) [s]."""
    evaluation = evaluate(problem, intervals)
    if not evaluation.within_limits:
        return False
    dense = dense_limit_ratios(problem, evaluation.spline, evaluation.times)
    return all(value <= 1.0 + FEASIBILITY_TOLERANCE for value in dense.values())


def ground_truth(
    problem: PlanProblem, cache: SqpSolver, rng: np.random.Generator, settings: GenerationSettings
) -> dict[str, Any] | None:
    """Best verified-feasible plan over the heuristic start and perturbed copies; None if none is feasible."""
    heuristic = heuristic_start(problem)
    starts: list[np.ndarray | None] = [None]
    starts += [heuristic.intervals * np.exp(settings.perturb_sigma * rng.normal(size=heuristic.intervals.shape))
               for _ in range(settings.n_perturbed)]
    best: dict[str, Any] | None = None
    first: dict[str, Any] = {}
    for number, start in enumerate(starts):
        try:
            # a perturbed heuristic start is still one; the labels are one-span interval shapes: no pressed split
            result = plan(problem, cache, initial_intervals=start, split_pressed=False)
        except TrajplanError:
            continue
        except ValueError:
            # The SQP can return non-finite intervals (NaN objective from a degenerate iterate), which
            # core.planner passes to scipy unchecked; such a start counts as failed.
            continue
        intervals = np.diff(result.waypoint_times)
        if number == 0:
            first = {"sqp_ms": result.timings_ms["sqp"], "iterations": result.iterations}
        if not verified_feasible(problem, intervals):
            continue
        if best is None or result.objective < best["objective"]:
            best = {
                "intervals": intervals,
                "coefficients": result.coefficients,
                "duration": result.duration,
                "jerk": result.jerk,
                "objective": result.objective,
                "optimal": result.status == "optimal",
                "iterations": result.iterations,
            }
    if best is None:
        return None
    best["heuristic_objective"] = heuristic.objective
    best["heuristic_sqp_ms"] = first.get("sqp_ms", float("nan"))
    best["heuristic_iterations"] = first.get("iterations", -1)
    return best


def make_trajectory(
    index: int, settings: GenerationSettings, profile: RobotProfile, cache: SqpSolver
) -> dict[str, Any]:
    """Trajectory `index` of the dataset (deterministic in settings.seed and index)."""
    rng = np.random.default_rng([settings.seed, index])
    split, length, motion = _draw_mix(rng, settings.lengths)
    start = time.perf_counter()
    for attempt in range(1, _MAX_ATTEMPTS + 1):
        waypoints = sample_path(profile, rng, length, MOTIONS[motion], settings.roll_step)
        weight = float(rng.uniform(0.0, 1.0))
        overrides = _draw_limits(profile, rng, settings.default_limits_probability)
        if waypoints is None:
            continue
        problem = PlanProblem.create(profile, waypoints, weight, overrides)
        truth = ground_truth(problem, cache, rng, settings)
        if truth is None:
            continue
        limits = problem.limits
        return {
            "index": index, "split": split, "motion": motion, "attempts": attempt,
            "waypoints": waypoints, "jerk_weight": weight,
            "limits": np.stack([limits.velocity, limits.acceleration, limits.jerk]),
            "generation_ms": (time.perf_counter() - start) * 1e3, **truth,
        }
    raise RuntimeError(f"trajectory {index}: no feasible path in {_MAX_ATTEMPTS} attempts")


# ------------------------------------------------------------------------------------------------ shards


def shard_path(data_dir: Path, shard: int) -> Path:
    return data_dir / "shards" / f"shard_{shard:05d}.npz"


def pack(records: Sequence[dict[str, Any]]) -> dict[str, np.ndarray]:
    """Records → the shard's arrays: ragged fields concatenated along axis 0, `lengths` (N,) splits them."""
    out: dict[str, np.ndarray] = {"lengths": np.array([len(r["waypoints"]) for r in records], dtype=np.int64)}
    for name in ("waypoints", "intervals", "coefficients"):
        out[name] = np.concatenate([np.asarray(r[name], dtype=float) for r in records])
    for name in _STORED_ARRAYS:
        if name not in out:
            out[name] = np.array([r[name] for r in records])
    return out


def _worker_init() -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")


_CACHE: SqpSolver | None = None


def build_shard(task: tuple[str, dict[str, Any], int]) -> tuple[int, int, float]:
    """Make shard `shard` and write it atomically. Returns (shard, trajectories, seconds)."""
    global _CACHE
    data_dir, settings_dict, shard = task
    settings = GenerationSettings.from_dict(settings_dict)
    if _CACHE is None:
        _CACHE = SqpSolver(SolverSettings(**settings.solver))
    profile = load_profile(settings.robot)
    start = time.perf_counter()
    first = shard * settings.shard_size
    last = min(first + settings.shard_size, settings.count)
    records = [make_trajectory(i, settings, profile, _CACHE) for i in range(first, last)]
    path = shard_path(Path(data_dir), shard)
    tmp = path.with_name(path.stem + f".tmp{os.getpid()}.npz")
    np.savez(tmp, **pack(records))  # type: ignore[arg-type]
    os.replace(tmp, path)
    return shard, len(records), time.perf_counter() - start


def generate(data_dir: Path, settings: GenerationSettings, workers: int = 1, progress: bool = True) -> dict:
    """Make every missing shard with `workers` spawned processes, then write and return the manifest."""
    from tqdm import tqdm

    data_dir = Path(data_dir)
    (data_dir / "shards").mkdir(parents=True, exist_ok=True)
    settings_file = data_dir / "settings.json"
    if settings_file.exists():
        stored = json.loads(settings_file.read_text())
        if GenerationSettings.from_dict(stored).to_dict() != settings.to_dict():
            raise ValueError(f"{settings_file} holds other settings; use another data dir or the same settings")
    else:
        settings_file.write_text(json.dumps(settings.to_dict(), indent=2))
    missing = [s for s in range(settings.n_shards) if not shard_path(data_dir, s).exists()]
    done = settings.count - sum(
        min(settings.shard_size, settings.count - s * settings.shard_size) for s in missing
    )
    tasks = [(str(data_dir), settings.to_dict(), s) for s in missing]
    log = data_dir / "generation_log.jsonl"
    bar = tqdm(total=settings.count, initial=done, unit="traj", disable=not progress, smoothing=0.05)
    if tasks:
        if workers <= 1:
            results: Iterable[tuple[int, int, float]] = map(build_shard, tasks)
            _run(results, bar, log, settings)
        else:
            context = mp.get_context("spawn")
            with context.Pool(workers, initializer=_worker_init) as pool:
                _run(pool.imap_unordered(build_shard, tasks), bar, log, settings)
    bar.close()
    manifest = write_manifest(data_dir, settings)
    return manifest


def _run(results: Iterable[tuple[int, int, float]], bar: Any, log: Path, settings: GenerationSettings) -> None:
    with log.open("a") as handle:
        for shard, count, seconds in results:
            bar.update(count)
            handle.write(json.dumps({"shard": shard, "count": count, "seconds": seconds,
                                     "time": time.time()}) + "\n")
            handle.flush()


# ------------------------------------------------------------------------------------------ reading back


@dataclass
class Trajectory:
    """One stored trajectory. waypoints (I, K) [rad]; intervals (I − 1,) [s]; coefficients (I + 4, K) [rad];
    limits (3, K): velocity, acceleration, jerk."""

    index: int
    split: str
    motion: str
    waypoints: np.ndarray
    intervals: np.ndarray
    coefficients: np.ndarray
    jerk_weight: float
    limits: np.ndarray
    duration: float
    jerk: float
    objective: float
    optimal: bool
    iterations: int
    heuristic_objective: float
    heuristic_sqp_ms: float
    heuristic_iterations: int

    @property
    def n_waypoints(self) -> int:
        return int(self.waypoints.shape[0])

    def problem(self, profile: RobotProfile) -> PlanProblem:
        overrides: dict[str, Sequence[float] | None] = {
            name: self.limits[row] for row, name in enumerate(("velocity", "acceleration", "jerk"))
        }
        return PlanProblem.create(profile, self.waypoints, self.jerk_weight, overrides)


def unpack(arrays: dict[str, np.ndarray]) -> list[Trajectory]:
    lengths = arrays["lengths"]
    bounds = np.concatenate([[0], np.cumsum(lengths)])
    out = []
    for row, n in enumerate(lengths):
        i0, i1 = int(bounds[row]), int(bounds[row + 1])
        out.append(
            Trajectory(
                index=int(arrays["index"][row]),
                split=SPLITS[int(arrays["split"][row])],
                motion=MOTIONS[int(arrays["motion"][row])],
                waypoints=arrays["waypoints"][i0:i1],
                intervals=arrays["intervals"][i0 - row : i1 - row - 1],
                coefficients=arrays["coefficients"][i0 + 4 * row : i1 + 4 * (row + 1)],
                jerk_weight=float(arrays["jerk_weight"][row]),
                limits=arrays["limits"][row],
                duration=float(arrays["duration"][row]),
                jerk=float(arrays["jerk"][row]),
                objective=float(arrays["objective"][row]),
                optimal=bool(arrays["optimal"][row]),
                iterations=int(arrays["iterations"][row]),
                heuristic_objective=float(arrays["heuristic_objective"][row]),
                heuristic_sqp_ms=float(arrays["heuristic_sqp_ms"][row]),
                heuristic_iterations=int(arrays["heuristic_iterations"][row]),
            )
        )
        assert out[-1].n_waypoints == n
    return out


def shard_files(data_dir: Path) -> list[Path]:
    return sorted((Path(data_dir) / "shards").glob("shard_[0-9][0-9][0-9][0-9][0-9].npz"))


def load_dataset(data_dir: Path, split: str | None = None) -> list[Trajectory]:
    """Every stored trajectory (of `split` if given), in index order."""
    out: list[Trajectory] = []
    for path in shard_files(data_dir):
        with np.load(path) as data:
            out.extend(unpack({k: data[k] for k in data.files}))
    out.sort(key=lambda t: t.index)
    return [t for t in out if split is None or t.split == split]


# -------------------------------------------------------------------------------------------- manifest


def git_commit() -> str:
    """HEAD of the repository holding this file, with `-dirty` when tracked files differ; "unknown" outside."""
    root = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True,
                                check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return commit + ("-dirty" if dirty else "")


def content_hash(data_dir: Path) -> str:
    """sha256 over every shard's arrays except timings, in shard order, floats rounded to HASH_DECIMALS.

    The SQP's results depend on the solver's history in a process at the 1e-14 level, so the hash is taken
    over rounded values: a regeneration gives the same hash unless a value falls within that noise of a
    rounding boundary (about 1e-8 per value)."""
    digest = hashlib.sha256()
    for path in shard_files(data_dir):
        with np.load(path) as data:
            for name in _STORED_ARRAYS:
                if name in _TIMING_ARRAYS:
                    continue
                array = np.ascontiguousarray(data[name])
                if array.dtype.kind == "f":
                    array = np.round(array, HASH_DECIMALS) + 0.0  # + 0.0 turns −0.0 into 0.0
                digest.update(name.encode())
                digest.update(str(array.dtype).encode() + str(array.shape).encode())
                digest.update(array.tobytes())
    return digest.hexdigest()


def write_manifest(data_dir: Path, settings: GenerationSettings) -> dict[str, Any]:
    """Counts and provenance of a complete dataset → `<data_dir>/manifest.json`."""
    manifest = dataset_manifest(data_dir, settings)
    if not manifest["complete"]:
        raise RuntimeError(f"{data_dir}: {manifest['counts']['total']} trajectories stored, {settings.count} expected")
    (data_dir / "manifest.json").write_text(json.dumps(manifest, indent=2))
    return manifest


def stored_manifest(data_dir: Path) -> dict[str, Any]:
    """The manifest of the dataset in `data_dir`: its manifest.json when generation finished, else the counts and
    provenance of the shards made so far (`"complete": false`: a dataset still growing, trained on as it is)."""
    data_dir = Path(data_dir)
    if (data_dir / "manifest.json").exists():
        return dict(json.loads((data_dir / "manifest.json").read_text()))
    settings_file = data_dir / "settings.json"
    if not settings_file.exists():
        raise FileNotFoundError(f"{data_dir}: no manifest.json or settings.json: not a dataset")
    return dataset_manifest(data_dir, GenerationSettings.from_dict(json.loads(settings_file.read_text())))


def dataset_manifest(data_dir: Path, settings: GenerationSettings) -> dict[str, Any]:
    """Counts and provenance of the trajectories stored in `data_dir`, and whether all `settings.count` are."""
    trajectories = load_dataset(data_dir)
    lengths: dict[str, int] = {}
    for t in trajectories:
        lengths[str(t.n_waypoints)] = lengths.get(str(t.n_waypoints), 0) + 1
    seconds = 0.0
    log = data_dir / "generation_log.jsonl"
    if log.exists():
        seconds = sum(json.loads(line)["seconds"] for line in log.read_text().splitlines() if line.strip())
    return {
        "format": 1,
        "complete": len(trajectories) == settings.count,
        "settings": settings.to_dict(),
        "seed": settings.seed,
        "counts": {
            "total": len(trajectories),
            **{split: sum(t.split == split for t in trajectories) for split in SPLITS},
            "by_length": dict(sorted(lengths.items(), key=lambda kv: int(kv[0]))),
            "by_motion": {m: sum(t.motion == m for t in trajectories) for m in MOTIONS},
            "optimal": sum(t.optimal for t in trajectories),
        },
        "solver_settings": settings.solver,
        "code_version": git_commit(),
        "content_hash": content_hash(data_dir),
        "worker_seconds": seconds,
    }
