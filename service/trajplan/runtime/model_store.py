"""The model store: versioned warm-start models on disk, checked on load, and the `ModelWarmStart` predictor.

Layout:

    model_store/<robot>/DEFAULT                  one line: the default version
    model_store/<robot>/<version>/
        model.safetensors                        weights (safetensors: no pickle is ever loaded)
        config.json                              {"format", "robot", "version", "model": ModelConfig}
        normalisation.json                       `core.model.Normalisation`
        metrics.json                             training (and, once evaluated, evaluation) metrics
        dataset_manifest.json                    the manifest of the dataset it was trained on
        checksums.json                           sha256 of each file above

`load_model` refuses (ModelError, naming the file and what differs) a missing file, a checksum mismatch, a
config for another robot or DOF, unknown config keys, tensors missing, extra or of another shape than the
config's model has, and non-finite weights or statistics.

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
    ModelConfig,
    Normalisation,
    WarmStartModel,
    build_model,
    featurize,
    shared_time_law,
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
FILES = (WEIGHTS, CONFIG, NORMALISATION, METRICS, MANIFEST)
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


def write_checksums(directory: Path) -> None:
    _write_json(directory / CHECKSUMS, {name: sha256(directory / name) for name in FILES})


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
    write_checksums(directory)
    return directory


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
    )


def _check_files(directory: Path) -> None:
    """Every file of a version there, each with the sha256 its checksums.json lists. Raises ModelError."""
    missing = [name for name in (*FILES, CHECKSUMS) if not (directory / name).is_file()]
    if missing:
        raise ModelError(f"model {directory}: missing {', '.join(missing)}")
    checksums = _read_json(directory, CHECKSUMS)
    if not isinstance(checksums, dict) or set(checksums) != set(FILES):
        raise ModelError(f"model {directory}: {CHECKSUMS} must list exactly {', '.join(FILES)}")
    for name in FILES:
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
        )

    def forward(self, problems: Sequence[PlanProblem]) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
        """Raw outputs for usable problems of one batch: (outputs as numpy, shares (B, I_pad), duration (B,))."""
        batch = featurize(
            [p.waypoints for p in problems],
            [p.jerk_weight for p in problems],
            [(p.limits.velocity, p.limits.acceleration, p.limits.jerk) for p in problems],
            self.loaded.normalisation,
            with_prior=self.loaded.config.time_law_prior,
            timing=self.loaded.config.timing_features,
        ).to(self._device)
        with self._lock, torch.inference_mode():
            outputs = self.loaded.model(batch)
            shares, duration = shared_time_law(outputs, batch.lengths, self.loaded.normalisation)
        raw = {k: v.float().cpu().numpy() for k, v in outputs.items()}
        return raw, shares.double().cpu().numpy(), duration.double().cpu().numpy()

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
