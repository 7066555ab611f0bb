"""The model store: versioned warm-start models on disk, checked on load, and the `ModelWarmStart` predictor.

Layout:

    model_store/<robot>/DEFAULT                  one line: the default version
    model_store/<robot>/<version>/
        model.safetensors                        weights (safetensors: no pickle is ever loaded)
        config.json                              {"format", "robot", "version", "model": ModelConfig}
        normalisation.json                       `core.model.Normalisation`
        metrics.json                             training (and, once evaluated, evaluation) metrics
        dataset_manifest.json                    the manifests of the datasets it was trained on
        model.onnx                               transformers only: the inference graph (`InferenceGraph`),
                                                 exported at save; ONNX Runtime serves it on the CPU
        checksums.json                           sha256 of each file above

`load_model` refuses (ModelError, naming the file and what differs) a missing file, a checksum mismatch, a
config for another robot or DOF, unknown config keys, tensors missing, extra or of another shape than the
config's model has, and non-finite weights or statistics.

Inference: the torch module trains and runs batches. A stored transformer also has its exported graph, which
`save_model` checks against the module (`GRAPH_TOLERANCE`) before writing it; ONNX Runtime runs a lone path
through it, 1.6–1.8× faster than torch at up to 24 waypoints on one core and 1.3× at 48 (fewer and cheaper
operator calls), while from 2–8 paths on torch's batched kernels are faster (`bench/RESULTS.md`, session 10).
A version without a graph (an LSTM, or one stored before) runs in torch alone.

Discovery (`model_location`, used by `trajplan serve`, `plan` and `bench` alike): `TRAJPLAN_MODEL_DIR` when set,
else `SHIPPED_STORE`, the store installed inside the package (`trajplan/model_store`: in a checkout a link to
the repository's `model_store/`, in a wheel, a site-packages install or the image the files themselves), so it
is found from any working directory.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import math
import os
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from trajplan.core.model import (
    MIN_ATTENTION_ROW,
    InferenceGraph,
    ModelConfig,
    Normalisation,
    WarmStartModel,
    build_model,
    featurize,
)
from trajplan.core.problem import PlanProblem
from trajplan.core.robot import DEFAULT_ROBOT
from trajplan.errors import ModelError

if TYPE_CHECKING:
    from trajplan.config import Settings

log = logging.getLogger(__name__)

FORMAT = 1
WEIGHTS = "model.safetensors"
CONFIG = "config.json"
NORMALISATION = "normalisation.json"
METRICS = "metrics.json"
MANIFEST = "dataset_manifest.json"
CHECKSUMS = "checksums.json"
GRAPH = "model.onnx"
FILES = (WEIGHTS, CONFIG, NORMALISATION, METRICS, MANIFEST)
# The graph's outputs may differ from the module's by this much, relative to max(1, |output|): float32 kernels
# that sum in another order (v2's predicted intervals, 160 random walks of 2–48 waypoints: 6.5e-6 at most)
GRAPH_TOLERANCE = 1e-5
GRAPH_INPUTS = ("tokens", "lengths", "condition", "prior")
GRAPH_OUTPUTS = ("coef", "share_logits", "log_duration", "shares", "duration")
DEFAULT_POINTER = "DEFAULT"
LSTM_POINTER = "LSTM"  # the LSTM baseline the benchmark compares with (never loaded by the service)
# The store installed with the package: <store>/<robot>/DEFAULT names the default version.
SHIPPED_STORE = Path(__file__).resolve().parents[1] / "model_store"


def sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _write_json(path: Path, data: Any) -> None:
    path.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")


def _stored_files(directory: Path) -> tuple[str, ...]:
    """The files a version's checksums cover: FILES, and the graph where there is one."""
    return (*FILES, GRAPH) if (directory / GRAPH).is_file() else FILES


def write_checksums(directory: Path) -> None:
    _write_json(directory / CHECKSUMS, {name: sha256(directory / name) for name in _stored_files(directory)})


def save_model(
    store: Path,
    robot: str,
    version: str,
    model: WarmStartModel,
    normalisation: Normalisation,
    metrics: dict[str, Any],
    manifest: dict[str, Any],
) -> Path:
    """Write a model version into store/<robot>/<version>/ (replacing one there). Returns the folder."""
    if not version or "/" in version or version.startswith(".") or version == DEFAULT_POINTER:
        raise ValueError(f"bad model version name {version!r}")
    directory = Path(store) / robot / version
    directory.mkdir(parents=True, exist_ok=True)
    tensors = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    save_file(tensors, str(directory / WEIGHTS), metadata={"format": str(FORMAT), "robot": robot,
                                                          "version": version})
    # safetensors writes the file owner-only (0600); the image runs the service as another user
    os.chmod(directory / WEIGHTS, 0o644)
    _write_json(directory / CONFIG, {"format": FORMAT, "robot": robot, "version": version,
                                     "model": model.config.to_dict()})
    _write_json(directory / NORMALISATION, normalisation.to_dict())
    _write_json(directory / METRICS, metrics)
    _write_json(directory / MANIFEST, manifest)
    (directory / GRAPH).unlink(missing_ok=True)
    if model.config.architecture == "transformer":
        export_graph(model, normalisation, directory / GRAPH)
    write_checksums(directory)
    return directory


def _sample_batch(config: ModelConfig, norm: Normalisation, lengths: Sequence[int], seed: int) -> tuple[Any, ...]:
    """Graph inputs (torch tensors, in GRAPH_INPUTS order) for random walks of `lengths` waypoints at the default
    limits, padded as the graph wants them. Each joint's steps are spread as in the training set
    (`Normalisation.step_std`): a step far beyond any it was trained on gives a feature in the thousands (the Gen3
    datasets never turn the last joint within a path: step_std 1e-4), where float32 rounding decides the outputs
    (`v4` on a walk of 65 waypoints, 0.2 rad a step: coefficients 5e-4 off their float64 values in ONNX Runtime,
    3e-6 in torch)."""
    rng = np.random.default_rng(seed)
    limits = (norm.default_velocity, norm.default_acceleration, norm.default_jerk)
    spread = norm.step_std * norm.default_velocity  # rad per step
    walks = [norm.value_mean + np.cumsum(rng.normal(size=(n, config.dof)) * spread, axis=0) for n in lengths]
    batch = featurize(walks,
                      list(rng.uniform(0.0, 1.0, len(lengths))), [limits] * len(lengths), norm,
                      with_prior=config.time_law_prior, timing=config.timing_features, min_length=MIN_ATTENTION_ROW)
    return batch.graph_inputs()


def export_graph(model: WarmStartModel, norm: Normalisation, path: Path) -> None:
    """Write `InferenceGraph(model)` as an ONNX graph to `path`, for any batch size and 2..max_waypoints
    waypoints, after checking its outputs against the module's on mixed-length batches (ModelError where they
    differ by more than GRAPH_TOLERANCE)."""
    import warnings

    config = model.config
    graph = InferenceGraph(model, norm).eval()
    longest = max(config.max_waypoints, MIN_ATTENTION_ROW)
    example = _sample_batch(config, norm, [min(config.max_waypoints, 20)] * 2, seed=0)
    batch_dim = torch.export.Dim("batch", min=1, max=4096)
    length_dim: Any = torch.export.Dim("length", min=MIN_ATTENTION_ROW, max=longest) \
        if longest > MIN_ATTENTION_ROW else torch.export.Dim.STATIC  # every batch padded to MIN_ATTENTION_ROW
    shapes = ({0: batch_dim, 2: length_dim}, {0: batch_dim}, {0: batch_dim}, {0: batch_dim, 1: length_dim})
    names = GRAPH_INPUTS[: len(example)]
    exporter_log = logging.getLogger("torch.onnx")
    level = exporter_log.level
    with warnings.catch_warnings(), torch.inference_mode(False):
        warnings.simplefilter("ignore")  # the exporter's progress and deprecation notes
        exporter_log.setLevel(logging.ERROR)
        try:
            program = torch.onnx.export(graph, example, dynamo=True, verbose=False, input_names=list(names),
                                        output_names=list(GRAPH_OUTPUTS), dynamic_shapes=shapes[: len(example)])
        finally:
            exporter_log.setLevel(level)
    if program is None:
        raise ModelError(f"model {path.parent}: the ONNX export returned no graph")
    program.save(str(path))
    session = _graph_session(path, threads=1)
    for seed, lengths in enumerate(([2, 3, 5], [config.max_waypoints], [config.max_waypoints // 2 + 1, 7, 2])):
        inputs = _sample_batch(config, norm, [min(n, config.max_waypoints) for n in lengths], seed=seed + 1)
        with torch.inference_mode():
            expected = [t.numpy() for t in graph(*inputs)]
        found = session.run(None, {name: t.numpy() for name, t in zip(names, inputs, strict=True)})
        for name, want, got in zip(GRAPH_OUTPUTS, expected, found, strict=True):
            error = float(np.max(np.abs(want - got) / np.maximum(1.0, np.abs(want))))
            if not error <= GRAPH_TOLERANCE:
                path.unlink()
                raise ModelError(f"model {path.parent}: the exported graph's {name} differs from the module's by "
                                 f"{error:.2e} (at most {GRAPH_TOLERANCE:g})")


def _graph_session(path: Path, threads: int) -> Any:
    """An ONNX Runtime session for the graph at `path`, on `threads` CPU threads."""
    import onnxruntime

    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    options.log_severity_level = 3  # errors only
    return onnxruntime.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])


def update_metrics(directory: Path, section: str, values: dict[str, Any]) -> None:
    """Set metrics[section] = values in a stored version and refresh its checksums."""
    directory = Path(directory)
    metrics = json.loads((directory / METRICS).read_text())
    metrics[section] = values
    _write_json(directory / METRICS, metrics)
    write_checksums(directory)


def set_default_version(store: Path, robot: str, version: str, pointer: str = DEFAULT_POINTER) -> None:
    """Point `pointer` (DEFAULT: the service's model; LSTM_POINTER: the benchmark's LSTM baseline) at `version`."""
    folder = Path(store) / robot
    if not (folder / version / CONFIG).is_file():
        raise ModelError(f"model store {folder}: no version {version!r} to make the default")
    tmp = folder / (pointer + ".tmp")
    tmp.write_text(version + "\n")
    os.replace(tmp, folder / pointer)


def resolve(store: Path, robot: str, version: str | None = None, pointer: str = DEFAULT_POINTER) -> Path:
    """The folder of `version`, or of the version `pointer` names. Raises ModelError when absent."""
    folder = Path(store) / robot
    if version is None:
        pointer_file = folder / pointer
        if not pointer_file.is_file():
            raise ModelError(f"model store {folder}: no {pointer} pointer (no such model for {robot})")
        version = pointer_file.read_text().strip()
    directory = folder / version
    if not directory.is_dir():
        raise ModelError(f"model store {folder}: version {version!r} not found")
    return directory


def store_location(settings: Settings) -> Path:
    """The model store in use (or one version's folder): `model_dir` (TRAJPLAN_MODEL_DIR), else SHIPPED_STORE."""
    return settings.model_dir if settings.model_dir is not None else SHIPPED_STORE


def model_location(settings: Settings) -> Path | None:
    """Where the warm-start model comes from: `store_location` when it holds a default model for the settings'
    `default_robot` (or is one version's folder), else None (heuristic warm start; also when `warm_start_model`
    is off)."""
    if not settings.warm_start_model:
        return None
    location = store_location(settings)
    if _is_store_without_default(location, settings.default_robot):
        if settings.model_dir is not None:
            log.warning(
                "model store %s has no default model for %s: heuristic warm start", location, settings.default_robot
            )
        return None
    return location


def _is_store_without_default(location: Path, robot: str) -> bool:
    """A model store (not one version's folder) holding no DEFAULT pointer for `robot`, e.g. an operator's store
    before a model ships. A DEFAULT that names a missing or broken version still fails loudly."""
    return not (location / CONFIG).is_file() and not (location / robot / DEFAULT_POINTER).is_file()


def load_predictor(
    location: Path, *, robot: str = DEFAULT_ROBOT, torch_threads: int = 1, max_batch: int = 32
) -> ModelWarmStart:
    """The learned warm start for `robot` from `location`: one version's folder (it holds config.json) or a store
    whose `robot`'s DEFAULT version is loaded (the service names its `default_robot` setting; DEFAULT_ROBOT is
    for the scripts). Raises ModelError when it cannot."""
    with contextlib.suppress(RuntimeError):  # interop threads can only be set once per process
        torch.set_num_interop_threads(1)
    if (location / CONFIG).is_file():
        loaded = load_model(location, robot=robot)
        return ModelWarmStart(loaded, max_batch=max_batch, threads=torch_threads)
    return ModelWarmStart.from_store(location, robot, max_batch=max_batch, threads=torch_threads)


@dataclass
class LoadedModel:
    """A checked model: the module in eval mode on `device`, and what was stored with it."""

    robot: str
    version: str
    model: WarmStartModel
    config: ModelConfig
    normalisation: Normalisation
    metrics: dict[str, Any]
    manifest: dict[str, Any]
    directory: Path
    graph: Path | None = None  # the checked ONNX graph, where the version has one and the model is on the CPU


def _read_json(directory: Path, name: str) -> Any:
    try:
        return json.loads((directory / name).read_text())
    except (OSError, ValueError) as error:
        raise ModelError(f"model {directory}: cannot read {name}: {error}") from error


def load_model(
    directory: Path, *, robot: str | None = None, dof: int | None = None, device: str = "cpu"
) -> LoadedModel:
    """Load and check the model in `directory`; `robot` and `dof`, when given, must match its config."""
    directory = Path(directory)
    _check_files(directory)
    stored = _read_json(directory, CONFIG)
    if not isinstance(stored, dict) or stored.get("format") != FORMAT:
        found = stored.get("format") if isinstance(stored, dict) else None
        raise ModelError(f"model {directory}: {CONFIG} format {found!r} is not {FORMAT}")
    try:
        config = ModelConfig.from_dict(stored["model"])
    except (KeyError, TypeError, ValueError) as error:
        raise ModelError(f"model {directory}: bad model config: {error}") from error
    if robot is not None and stored.get("robot") != robot:
        raise ModelError(f"model {directory}: trained for robot {stored.get('robot')!r}, not {robot!r}")
    if dof is not None and config.dof != dof:
        raise ModelError(f"model {directory}: config has {config.dof} joints, the robot {dof}")
    try:
        normalisation = Normalisation.from_dict(_read_json(directory, NORMALISATION), config.dof)
    except (TypeError, ValueError) as error:
        raise ModelError(f"model {directory}: bad {NORMALISATION}: {error}") from error
    model = build_model(config)
    model.load_state_dict(_checked_weights(directory, model), strict=True)
    model.to(device).eval()
    return LoadedModel(
        robot=str(stored.get("robot")),
        version=str(stored.get("version", directory.name)),
        model=model,
        config=config,
        normalisation=normalisation,
        metrics=_read_json(directory, METRICS),
        manifest=_read_json(directory, MANIFEST),
        directory=directory,
        graph=directory / GRAPH if (directory / GRAPH).is_file() and torch.device(device).type == "cpu" else None,
    )


def _check_files(directory: Path) -> None:
    """Every file of a version there, each with the sha256 its checksums.json lists. Raises ModelError."""
    missing = [name for name in (*FILES, CHECKSUMS) if not (directory / name).is_file()]
    if missing:
        raise ModelError(f"model {directory}: missing {', '.join(missing)}")
    checksums = _read_json(directory, CHECKSUMS)
    if isinstance(checksums, dict) and GRAPH in checksums and not (directory / GRAPH).is_file():
        raise ModelError(f"model {directory}: missing {GRAPH}")
    stored = _stored_files(directory)
    if not isinstance(checksums, dict) or set(checksums) != set(stored):
        raise ModelError(f"model {directory}: {CHECKSUMS} must list exactly {', '.join(stored)}")
    for name in stored:
        actual = sha256(directory / name)
        if actual != checksums[name]:
            raise ModelError(f"model {directory}: {name} checksum mismatch (file changed or corrupted: "
                             f"sha256 {actual[:12]}…, expected {str(checksums[name])[:12]}…)")


def _checked_weights(directory: Path, model: WarmStartModel) -> dict[str, torch.Tensor]:
    """The stored tensors: exactly the ones of `model` (built from the config), of its shapes, finite. Raises
    ModelError naming the first few that are not."""
    try:
        tensors = load_file(str(directory / WEIGHTS), device="cpu")
    except (SafetensorError, OSError, ValueError) as error:
        raise ModelError(f"model {directory}: cannot read {WEIGHTS}: {error}") from error
    expected = {k: tuple(v.shape) for k, v in model.state_dict().items()}
    found = {k: tuple(v.shape) for k, v in tensors.items()}
    problems = []
    if set(expected) - set(found):
        problems.append(f"missing tensors {sorted(set(expected) - set(found))[:5]}")
    if set(found) - set(expected):
        problems.append(f"unexpected tensors {sorted(set(found) - set(expected))[:5]}")
    problems += [f"{k} has shape {found[k]}, config needs {shape}" for k, shape in expected.items()
                 if k in found and found[k] != shape]
    if problems:
        raise ModelError(f"model {directory}: weights do not match config: {'; '.join(problems[:5])}")
    bad = [k for k, v in tensors.items() if v.is_floating_point() and not bool(torch.isfinite(v).all())]
    if bad:
        raise ModelError(f"model {directory}: non-finite weights in {bad[:5]}")
    return tensors


# The largest step feature (|Δq| / (v·step_std), `featurize`) a model serves. Over the Gen3 training sets (gen3_v1 and
# gen3_v2) it reaches 15.6 on joints 0–4; their tool paths never turn joint 5 within a path (IK to a tool position
# leaves it where it started: step_std is the floor 1e-4), and a path that does turn it gives features in the
# thousands, from which `v4`'s intervals were no better than the heuristic's (shape error 0.30–0.32 against
# 0.12–0.13 on tool paths, more SQP iterations; bench/RESULTS.md, session 11).
MAX_STEP_FEATURE = 16.0


class ModelWarmStart:
    """The learned warm start behind the core's `IntervalPredictor` protocol.

    `predict` runs the model over many problems in batched forward passes (up to `max_batch` paths each,
    grouped by length so little is padded) and returns, per problem, the shared time law's intervals
    (I − 1,) [s], or None where the model cannot serve it: another robot or DOF, more waypoints than
    `max_waypoints`, a non-finite or non-positive prediction. Whether a start keeps the position limits is the
    planner's to judge (`core.planner.plan` falls back to the heuristic start when that one is better): it
    evaluates the start anyway, in the worker pool, rather than here in the batch's one model thread.
    """

    def __init__(
        self, loaded: LoadedModel, *, max_batch: int = 64, threads: int | None = None
    ) -> None:
        if max_batch < 1:
            raise ValueError("max_batch must be ≥ 1")
        self.loaded = loaded
        self.version = loaded.version
        self.robot = loaded.robot
        self.max_waypoints = loaded.config.max_waypoints
        self.max_batch = max_batch
        self.last_inference_ms = 0.0
        self._device = next(loaded.model.parameters()).device
        self._lock = threading.Lock()
        if threads:
            torch.set_num_threads(threads)
        self._graph = InferenceGraph(loaded.model, loaded.normalisation).eval()
        self._session = _graph_session(loaded.graph, threads or 1) if loaded.graph is not None else None

    @classmethod
    def from_store(
        cls, store: Path, robot: str, version: str | None = None, *, dof: int | None = None,
        device: str = "cpu", max_batch: int = 64, threads: int | None = None, pointer: str = DEFAULT_POINTER,
    ) -> ModelWarmStart:
        loaded = load_model(resolve(store, robot, version, pointer), robot=robot, dof=dof, device=device)
        return cls(loaded, max_batch=max_batch, threads=threads)

    def usable(self, problem: PlanProblem) -> bool:
        return (
            problem.robot == self.robot
            and problem.dof == self.loaded.config.dof
            and 2 <= problem.n_waypoints <= self.max_waypoints
            and self.untrained_motion(problem) is None
        )

    def untrained_motion(self, problem: PlanProblem) -> str | None:
        """Why `problem`'s path lies outside what the model was trained on, None where it does not: a joint that
        moves between two waypoints by more than MAX_STEP_FEATURE of its training steps' spread (the model's step
        feature |Δq| / (v·step_std))."""
        norm = self.loaded.normalisation
        steps = np.abs(np.diff(problem.waypoints, axis=0)).max(axis=0)  # (K,) [rad]
        allowed = MAX_STEP_FEATURE * norm.step_std * problem.limits.velocity
        beyond = np.flatnonzero(steps > allowed)
        if beyond.size == 0:
            return None
        joint = int(beyond[np.argmax(steps[beyond] / allowed[beyond])])
        return (
            f"joint {joint} (0-based) moves up to {steps[joint]:.3g} rad between two waypoints, beyond the model's "
            f"training paths (at most {allowed[joint]:.3g} rad at its velocity limit): planned from the heuristic "
            "start"
        )

    def forward(self, problems: Sequence[PlanProblem]) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
        """Raw outputs for usable problems of one batch: (outputs as numpy, shares (B, I_pad), duration (B,)). A
        lone problem goes through the ONNX graph where the version has one, a batch through the torch module."""
        config = self.loaded.config
        session = self._session if len(problems) == 1 else None
        batch = featurize(
            [p.waypoints for p in problems],
            [p.jerk_weight for p in problems],
            [(p.limits.velocity, p.limits.acceleration, p.limits.jerk) for p in problems],
            self.loaded.normalisation,
            with_prior=config.time_law_prior,
            timing=config.timing_features,
            min_length=MIN_ATTENTION_ROW if session is not None else 0,
        )
        inputs = batch.graph_inputs()
        with self._lock:
            if session is not None:
                feeds = {name: t.numpy() for name, t in zip(GRAPH_INPUTS[: len(inputs)], inputs, strict=True)}
                found = session.run(None, feeds)
            else:
                with torch.inference_mode():
                    found = [t.cpu().numpy() for t in self._graph(*(t.to(self._device) for t in inputs))]
        coef, share_logits, log_duration, shares, duration = found
        raw = {"coef": coef, "share_logits": share_logits, "log_duration": log_duration}
        return raw, shares.astype(np.float64), duration.astype(np.float64)

    def predict(self, problems: Sequence[PlanProblem]) -> list[np.ndarray | None]:
        start = time.perf_counter()
        out: list[np.ndarray | None] = [None] * len(problems)
        usable = sorted((i for i, p in enumerate(problems) if self.usable(p)),
                        key=lambda i: problems[i].n_waypoints)
        for first in range(0, len(usable), self.max_batch):
            chunk = usable[first : first + self.max_batch]
            _, shares, duration = self.forward([problems[i] for i in chunk])
            for row, i in enumerate(chunk):
                intervals = duration[row] * shares[row, : problems[i].n_waypoints - 1]
                if not (np.all(np.isfinite(intervals)) and np.all(intervals > 0) and math.isfinite(duration[row])):
                    continue
                out[i] = intervals
        self.last_inference_ms = (time.perf_counter() - start) * 1e3
        return out
