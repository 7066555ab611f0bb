"""Training of the dual-encoder model and its ablation (paper "Training", "Training Configs").

Loss θ₁·SmoothL1(coefficients) + θ₂·L1(knots), on normalised targets (`core.model` describes them):
- coefficients: the free control points c_3..c_I as offsets from their waypoints over the per-joint spread σ_k;
- knots: the normalised interior knots t_i / T (i = 1..I−2, each joint's item predicts them from its own
  interval shares) and log T z-scored with the training set's mean and spread, one L1 term each, averaged.
Adam (lr 1e-3, weight decay 1e-4), ReduceLROnPlateau on the validation loss, batches of similar lengths padded
to their longest path. A checkpoint (model, optimiser, scheduler, history, RNG) is written atomically after
every epoch; a restarted run resumes from it. The best epoch by validation loss is what gets exported.
"""

from __future__ import annotations

import json
import math
import os
import random
import time
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from torch import nn

from trajplan.core.model import (
    Batch,
    ModelConfig,
    Normalisation,
    WarmStartModel,
    build_model,
    featurize,
    interval_mask,
    joint_shares,
    parameter_count,
)
from trajplan.core.robot import load_profile
from trajplan.learn.dataset import Trajectory, load_dataset, stored_manifest

if TYPE_CHECKING:
    from trajplan.runtime.model_store import LoadedModel

# variant → the ModelConfig fields it sets: the paper's model, its ablation, and the LSTM baseline
VARIANTS: dict[str, dict[str, Any]] = {
    "dual": {"context_encoder": True},
    "source_only": {"context_encoder": False},
    "lstm": {"architecture": "lstm"},
}


# The smallest step spread (Normalisation.step_std, |Δq| / v) a joint gets: that of a joint no training path moves
STEP_STD_FLOOR = 1e-4
# ... and the smallest coefficient spread (Normalisation.coef_std [rad]), that of the same joint
COEF_STD_FLOOR = 1e-4
# ModelConfig fields that hold no weights: a model trained on from a stored one (`init_from`) may change them
TRAINING_ONLY_FIELDS = ("dropout",)


@dataclass(frozen=True)
class TrainSettings:
    epochs: int = 30
    batch_size: int = 64
    lr: float = 1e-3
    weight_decay: float = 1e-4
    theta_coef: float = 1.0
    theta_knot: float = 1.0
    # "positions": L1 on the normalised interior knots (the paper's); "log_intervals": L1 on the log interval
    # shares, which weighs every interval's share alike instead of the cumulative drift of the knots;
    # "shared_log_intervals": the centred log shares and the duration of the joints' mean time law, the one the
    # planner gets (`shared_time_law`)
    knot_loss: str = "positions"
    plateau_patience: int = 2
    plateau_factor: float = 0.5
    seed: int = 0
    max_steps_per_epoch: int = 0  # 0: the whole training split each epoch
    grad_clip: float = 1.0


def compute_normalisation(train: Sequence[Trajectory], robot: str) -> Normalisation:
    """Statistics of the training split (the `Normalisation` fields)."""
    profile = load_profile(robot)
    values = np.concatenate([t.waypoints for t in train])
    steps = np.concatenate([np.abs(np.diff(t.waypoints, axis=0)) / t.limits[0] for t in train])
    offsets = np.concatenate([t.coefficients[3:-3] - t.waypoints[1:-1] for t in train])
    log_t = np.log([t.duration for t in train])
    return Normalisation(
        value_mean=values.mean(axis=0),
        value_std=np.maximum(values.std(axis=0), 1e-3),
        step_std=np.maximum(np.sqrt(np.mean(steps**2, axis=0)), STEP_STD_FLOOR),
        default_velocity=profile.limits.velocity.copy(),
        default_acceleration=profile.limits.acceleration.copy(),
        default_jerk=profile.limits.jerk.copy(),
        coef_std=np.maximum(np.sqrt(np.mean(offsets**2, axis=0)), COEF_STD_FLOOR),
        log_duration_mean=float(log_t.mean()),
        log_duration_std=float(max(log_t.std(), 1e-3)),
    )


@dataclass
class Targets:
    """coef: (B, K, I_pad) normalised offsets; coef_mask: (B, I_pad) interior waypoints; knots: (B, I_pad)
    normalised interior knots at positions 0..I−3; knot_mask: (B, I_pad); log_duration: (B,) z-scored;
    log_shares: (B, I_pad) log(h_i / T) at the real intervals 0..I−2 (0 elsewhere)."""

    coef: torch.Tensor
    coef_mask: torch.Tensor
    knots: torch.Tensor
    knot_mask: torch.Tensor
    log_duration: torch.Tensor
    log_shares: torch.Tensor

    def to(self, device: torch.device | str) -> Targets:
        return Targets(*(getattr(self, f).to(device) for f in
                         ("coef", "coef_mask", "knots", "knot_mask", "log_duration", "log_shares")))


def make_batch(
    trajectories: Sequence[Trajectory], norm: Normalisation, config: ModelConfig
) -> tuple[Batch, Targets]:
    """The batch of `trajectories` that a model with `config` reads (its prior and features), and its targets."""
    batch = featurize(
        [t.waypoints for t in trajectories],
        [t.jerk_weight for t in trajectories],
        [(t.limits[0], t.limits[1], t.limits[2]) for t in trajectories],
        norm,
        with_prior=config.time_law_prior,
        timing=config.timing_features,
    )
    count, dof, longest = len(trajectories), norm.value_mean.shape[0], batch.tokens.shape[2]
    coef = np.zeros((count, dof, longest), dtype=np.float32)
    coef_mask = np.zeros((count, longest), dtype=bool)
    knots = np.zeros((count, longest), dtype=np.float32)
    knot_mask = np.zeros((count, longest), dtype=bool)
    log_t = np.zeros(count, dtype=np.float32)
    log_shares = np.zeros((count, longest), dtype=np.float32)
    for b, t in enumerate(trajectories):
        n = t.n_waypoints
        coef[b, :, 1 : n - 1] = ((t.coefficients[3:-3] - t.waypoints[1:-1]) / norm.coef_std).T
        coef_mask[b, 1 : n - 1] = True
        times = np.cumsum(t.intervals)
        knots[b, : n - 2] = times[:-1] / times[-1]
        knot_mask[b, : n - 2] = True
        log_shares[b, : n - 1] = np.log(t.intervals / times[-1])
        log_t[b] = (math.log(t.duration) - norm.log_duration_mean) / norm.log_duration_std
    targets = Targets(*(torch.from_numpy(x) for x in (coef, coef_mask, knots, knot_mask, log_t, log_shares)))
    return batch, targets


def loss_terms(
    outputs: dict[str, torch.Tensor], batch: Batch, targets: Targets, knot_loss: str = "positions"
) -> tuple[torch.Tensor, torch.Tensor]:
    """(coefficient loss, knot loss), each a mean over the real entries of every joint's item; `knot_loss` as
    `TrainSettings.knot_loss`."""
    dof = outputs["coef"].shape[1]
    coef_mask = targets.coef_mask[:, None, :].expand_as(outputs["coef"])
    expected_coef = targets.coef.expand_as(outputs["coef"])
    coef_loss = nn.functional.smooth_l1_loss(outputs["coef"][coef_mask], expected_coef[coef_mask])
    if knot_loss == "log_intervals":
        return coef_loss, 0.5 * (_log_share_loss(outputs, batch, targets) + _duration_loss(outputs, targets))
    if knot_loss == "shared_log_intervals":
        return coef_loss, 0.5 * (_shared_shape_loss(outputs, batch, targets) + _shared_duration_loss(outputs, targets))
    shares = joint_shares(outputs, batch.lengths)
    predicted = torch.cumsum(shares, dim=-1)  # (B, K, I): position i holds t_{i+1} / T
    knot_mask = targets.knot_mask[:, None, :].expand(-1, dof, -1)
    expected = targets.knots[:, None, :].expand(-1, dof, -1)
    if knot_mask.any():
        knot_term = nn.functional.l1_loss(predicted[knot_mask], expected[knot_mask])
    else:  # only two-waypoint paths: no interior knot
        knot_term = predicted.sum() * 0.0
    return coef_loss, 0.5 * (knot_term + _duration_loss(outputs, targets))


def _duration_loss(outputs: dict[str, torch.Tensor], targets: Targets) -> torch.Tensor:
    votes = outputs["log_duration"]
    return nn.functional.l1_loss(votes, targets.log_duration[:, None].expand_as(votes))


def _shared_duration_loss(outputs: dict[str, torch.Tensor], targets: Targets) -> torch.Tensor:
    """L1 between the shared time law's normalised log duration (the joints' mean vote) and the optimum's."""
    return nn.functional.l1_loss(outputs["log_duration"].mean(dim=1), targets.log_duration)


def _shared_shape_loss(outputs: dict[str, torch.Tensor], batch: Batch, targets: Targets) -> torch.Tensor:
    """L1 of the centred log(p̂_i / p_i) over the real intervals, p̂ the shared time law's shares (the joints'
    mean, what the planner gets): the interval shape error's own measure, in L1."""
    shares = joint_shares(outputs, batch.lengths).mean(dim=1)  # (B, I_pad)
    mask = interval_mask(batch.lengths, shares.shape[-1])
    log_ratio = (torch.log(shares.clamp_min(1e-30)) - targets.log_shares).masked_fill(~mask, 0.0)
    centred = log_ratio - log_ratio.sum(-1, keepdim=True) / mask.sum(-1, keepdim=True).clamp_min(1)
    return centred.abs()[mask].mean()


def _log_share_loss(outputs: dict[str, torch.Tensor], batch: Batch, targets: Targets) -> torch.Tensor:
    """L1 between every joint's predicted log interval shares and the optimum's, over the real intervals."""
    logits = outputs["share_logits"]
    mask = interval_mask(batch.lengths, logits.shape[-1])[:, None, :].expand_as(logits)
    log_predicted = torch.log_softmax(logits.masked_fill(~mask, float("-inf")), dim=-1)
    return nn.functional.l1_loss(log_predicted[mask], targets.log_shares[:, None, :].expand_as(logits)[mask])


def batches(
    trajectories: Sequence[Trajectory], batch_size: int, rng: random.Random | None
) -> Iterator[list[Trajectory]]:
    """Batches of similar length: shuffle (when rng), sort within pools of 50 batches, shuffle the batches."""
    order = list(range(len(trajectories)))
    if rng is not None:
        rng.shuffle(order)
    pool = batch_size * 50
    chunks: list[list[int]] = []
    for start in range(0, len(order), pool):
        part = sorted(order[start : start + pool], key=lambda i: trajectories[i].n_waypoints)
        chunks += [part[i : i + batch_size] for i in range(0, len(part), batch_size)]
    if rng is not None:
        rng.shuffle(chunks)
    for chunk in chunks:
        yield [trajectories[i] for i in chunk]


def pick_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def _evaluate_loss(
    model: WarmStartModel, data: Sequence[Trajectory], norm: Normalisation, settings: TrainSettings,
    device: torch.device,
) -> dict[str, float]:
    model.eval()
    sums = {"loss": 0.0, "coef": 0.0, "knot": 0.0}
    count = 0
    with torch.no_grad():
        for group in batches(data, settings.batch_size, None):
            batch, targets = make_batch(group, norm, model.config)
            batch, targets = batch.to(device), targets.to(device)
            coef, knot = loss_terms(model(batch), batch, targets, settings.knot_loss)
            loss = settings.theta_coef * coef + settings.theta_knot * knot
            for key, value in (("loss", loss), ("coef", coef), ("knot", knot)):
                sums[key] += value.item() * len(group)
            count += len(group)
    return {k: v / max(count, 1) for k, v in sums.items()}


def _save_atomic(state: dict[str, Any], path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)


@dataclass
class _VariantRun:
    """One variant's training state, as its checkpoint holds it."""

    model: WarmStartModel
    optimiser: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.ReduceLROnPlateau
    history: dict[str, Any]
    best_state: dict[str, torch.Tensor] | None = None
    best_val: float = math.inf
    start_epoch: int = 0

    def keep_if_best(self, val_loss: float) -> None:
        if val_loss < self.best_val:
            self.best_val = val_loss
            self.best_state = {k: v.detach().cpu().clone() for k, v in self.model.state_dict().items()}

    def save(self, epoch: int, path: Path) -> None:
        _save_atomic(
            {
                "model": self.model.state_dict(),
                "optimiser": self.optimiser.state_dict(),
                "scheduler": self.scheduler.state_dict(),
                "history": json.dumps(self.history),
                "best_model": self.best_state,
                "best_val": self.best_val,
                "epoch": epoch,
                "torch_rng": torch.get_rng_state(),
            },
            path,
        )

    def resume(self, path: Path, device: torch.device) -> None:
        checkpoint = torch.load(path, map_location=device, weights_only=True)
        self.model.load_state_dict(checkpoint["model"])
        self.optimiser.load_state_dict(checkpoint["optimiser"])
        self.scheduler.load_state_dict(checkpoint["scheduler"])
        self.history = json.loads(checkpoint["history"])
        self.best_state, self.best_val = checkpoint["best_model"], float(checkpoint["best_val"])
        self.start_epoch = int(checkpoint["epoch"]) + 1
        torch.set_rng_state(checkpoint["torch_rng"].cpu())


def _new_run(variant: str, model_config: ModelConfig, settings: TrainSettings, device: torch.device) -> _VariantRun:
    """A freshly initialised model (seeded by settings.seed), its Adam optimiser and plateau scheduler."""
    torch.manual_seed(settings.seed)
    model = build_model(model_config).to(device)
    optimiser = torch.optim.Adam(model.parameters(), lr=settings.lr, weight_decay=settings.weight_decay)
    scheduler = torch.optim.lr_scheduler.ReduceLROnPlateau(
        optimiser, factor=settings.plateau_factor, patience=settings.plateau_patience
    )
    history: dict[str, Any] = {"variant": variant, "parameters": parameter_count(model), "epochs": []}
    return _VariantRun(model, optimiser, scheduler, history)


def _train_epoch(run: _VariantRun, train: Sequence[Trajectory], norm: Normalisation, settings: TrainSettings,
                 device: torch.device, epoch: int, bar_label: str, progress: bool) -> dict[str, Any]:
    """One epoch of optimiser steps over seeded batches; returns the mean training losses ("train"), the steps
    taken and their wall time ("step_ms" per step, "seconds" in all)."""
    from tqdm import tqdm

    run.model.train()
    rng = random.Random(settings.seed * 100_003 + epoch)
    groups = list(batches(train, settings.batch_size, rng))
    if settings.max_steps_per_epoch:
        groups = groups[: settings.max_steps_per_epoch]
    sums = {"loss": 0.0, "coef": 0.0, "knot": 0.0}
    count, step_seconds = 0, 0.0
    bar = tqdm(groups, desc=bar_label, disable=not progress, leave=False)
    for group in bar:
        tick = time.perf_counter()
        batch, targets = make_batch(group, norm, run.model.config)
        batch, targets = batch.to(device), targets.to(device)
        coef, knot = loss_terms(run.model(batch), batch, targets, settings.knot_loss)
        loss = settings.theta_coef * coef + settings.theta_knot * knot
        run.optimiser.zero_grad(set_to_none=True)
        loss.backward()
        if settings.grad_clip:
            nn.utils.clip_grad_norm_(run.model.parameters(), settings.grad_clip)
        run.optimiser.step()
        step_seconds += time.perf_counter() - tick
        for key, value in (("loss", loss), ("coef", coef), ("knot", knot)):
            sums[key] += value.item() * len(group)
        count += len(group)
        bar.set_postfix(loss=f"{sums['loss'] / count:.4f}")
    return {"train": {k: v / max(count, 1) for k, v in sums.items()}, "steps": len(groups),
            "step_ms": 1e3 * step_seconds / max(len(groups), 1), "seconds": step_seconds}


def train_variant(
    run_dir: Path,
    variant: str,
    train: Sequence[Trajectory],
    val: Sequence[Trajectory],
    norm: Normalisation,
    model_config: ModelConfig,
    settings: TrainSettings,
    device: torch.device,
    progress: bool = True,
    initial_state: dict[str, torch.Tensor] | None = None,
) -> dict[str, Any]:
    """Train one variant in run_dir/<variant>/ from `initial_state` (weights; random when None), resuming from
    its checkpoint. Returns the history."""
    folder = run_dir / variant
    folder.mkdir(parents=True, exist_ok=True)
    run = _new_run(variant, model_config, settings, device)
    if initial_state is not None:
        run.model.load_state_dict(initial_state)
    checkpoint_path = folder / "checkpoint.pt"
    if checkpoint_path.exists():
        run.resume(checkpoint_path, device)
    for epoch in range(run.start_epoch, settings.epochs):
        label = f"{variant} epoch {epoch + 1}/{settings.epochs}"
        trained = _train_epoch(run, train, norm, settings, device, epoch, label, progress)
        validation = _evaluate_loss(run.model, val, norm, settings, device)
        run.scheduler.step(validation["loss"])
        record = {"epoch": epoch + 1, "train": trained["train"], "val": validation,
                  "lr": run.optimiser.param_groups[0]["lr"],
                  **{k: trained[k] for k in ("steps", "step_ms", "seconds")}}
        run.history["epochs"].append(record)
        run.keep_if_best(validation["loss"])
        if progress:
            print(f"{variant} epoch {epoch + 1}: train {record['train']['loss']:.4f} val {validation['loss']:.4f} "
                  f"step {record['step_ms']:.1f} ms lr {record['lr']:.2g}", flush=True)
        run.save(epoch, checkpoint_path)
        (folder / "history.json").write_text(json.dumps(run.history, indent=2))
    if run.best_state is not None:  # else no epoch ran: the model as it is
        run.model.load_state_dict(run.best_state)
    history = run.history
    history["best_val"] = run.best_val
    history["model"] = run.model.cpu()
    return history


def plot_losses(histories: dict[str, dict[str, Any]], path: Path) -> None:
    """One PNG: training and validation loss per epoch of every variant."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for (variant, history), colour in zip(histories.items(), ("tab:blue", "tab:orange", "tab:green"), strict=False):
        epochs = [r["epoch"] for r in history["epochs"]]
        label = {"dual": "dual encoder", "source_only": "source encoder only", "lstm": "LSTM baseline"}.get(
            variant, variant
        )
        ax.plot(epochs, [r["train"]["loss"] for r in history["epochs"]], color=colour, label=f"{label} (train)")
        ax.plot(epochs, [r["val"]["loss"] for r in history["epochs"]], color=colour, ls="--",
                label=f"{label} (validation)")
    ax.set_xlabel("epoch")
    ax.set_ylabel("loss θ₁·SmoothL1(coef) + θ₂·L1(knots)")
    ax.set_yscale("log")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run_training(
    data_dirs: Path | Sequence[Path],
    run_dir: Path,
    *,
    variants: Sequence[str] = ("dual", "source_only"),
    settings: TrainSettings | None = None,
    model_config: ModelConfig | None = None,
    device: str = "auto",
    store: Path | None = None,
    version: str | None = None,
    set_default: bool = False,
    threads: int | None = None,
    progress: bool = True,
    model_fields: dict[str, Any] | None = None,
    init_from: str | None = None,
    refit_unseen_steps: bool = False,
) -> dict[str, Any]:
    """Train the variants on the train splits of the datasets in `data_dirs` (validation on their val splits),
    plot the loss curves into run_dir/loss_curves.png and, with `store` and `version`, export the dual model to
    store/<robot>/<version> (and a trained LSTM baseline to store/<robot>/<version>-lstm, named by the LSTM
    pointer). `model_fields`: ModelConfig fields set over the paper's defaults (e.g. fewer layers,
    `time_law_prior`). The model serves up to the longest training path's waypoint count.

    `init_from`: a version in `store` to start from instead of random weights (the dual variant from it, the LSTM
    from `<init_from>-lstm`), with its architecture and normalisation, so a model is extended to longer paths by
    training on for a few epochs; of `model_fields` only the TRAINING_ONLY_FIELDS apply then. With
    `refit_unseen_steps` the stored step spread and coefficient spread of every joint its training paths never
    moved (step spread at STEP_STD_FLOOR) are estimated again from these datasets: its step features were 0 in
    every path the model saw, and stay 0 on such paths, so the starting model computes the same on them while
    the new paths that move the joint get features of the usual size instead of thousands; and its coefficient
    targets, scaled by COEF_STD_FLOOR, would otherwise reach thousands and swamp the loss (measured: the
    training coefficient loss 41.2 in the first epoch of such a run, against 0.065 in v4's first)."""
    settings = settings or TrainSettings()
    if threads:
        torch.set_num_threads(threads)
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    data_dirs = [Path(data_dirs)] if isinstance(data_dirs, (str, Path)) else [Path(d) for d in data_dirs]
    manifests = [stored_manifest(d) for d in data_dirs]
    robots = {m["settings"]["robot"] for m in manifests}
    if len(robots) != 1:
        raise ValueError(f"the datasets are of different robots: {sorted(robots)}")
    robot = robots.pop()
    trajectories = [t for d in data_dirs for t in load_dataset(d)]
    train = [t for t in trajectories if t.split == "train"]
    val = [t for t in trajectories if t.split == "val"] or train[: max(1, len(train) // 5)]
    if not train:
        raise ValueError(f"{', '.join(map(str, data_dirs))}: no training trajectories")
    longest = max(t.n_waypoints for t in train)
    starts: dict[str, LoadedModel] = {}
    if refit_unseen_steps and init_from is None:
        raise ValueError("refit_unseen_steps refits a stored model's normalisation: give init_from")
    if init_from is not None:
        if store is None:
            raise ValueError("init_from names a version in the store: give the store")
        starts = _starting_models(Path(store), robot, init_from, variants)
        first = next(iter(starts.values()))
        norm = first.normalisation
        if refit_unseen_steps:
            unseen = norm.step_std <= STEP_STD_FLOOR
            fresh = compute_normalisation(train, robot)
            norm = replace(
                norm,
                step_std=np.where(unseen, fresh.step_std, norm.step_std),
                coef_std=np.where(unseen, fresh.coef_std, norm.coef_std),
            )
        kept = {k: v for k, v in (model_fields or {}).items() if k in TRAINING_ONLY_FIELDS}
        base = replace(first.config, max_waypoints=longest, **kept)
    else:
        norm = compute_normalisation(train, robot)
        base = model_config or ModelConfig(
            dof=train[0].waypoints.shape[1], max_waypoints=longest, **(model_fields or {})
        )
    (run_dir / "settings.json").write_text(json.dumps(
        {"train": asdict(settings), "model": base.to_dict(), "data_dirs": [str(d) for d in data_dirs],
         "init_from": init_from, "refit_unseen_steps": refit_unseen_steps}, indent=2))
    torch_device = pick_device(device)
    histories = {}
    for variant in variants:
        if variant in starts:
            config = replace(starts[variant].config, max_waypoints=base.max_waypoints,
                             **{k: getattr(base, k) for k in TRAINING_ONLY_FIELDS})
        else:
            config = ModelConfig(**{**base.to_dict(), **VARIANTS[variant]})
        initial = starts[variant].model.state_dict() if variant in starts else None
        histories[variant] = train_variant(run_dir, variant, train, val, norm, config, settings, torch_device,
                                           progress, initial)
    plot_losses(histories, run_dir / "loss_curves.png")
    summary: dict[str, Any] = {
        variant: {k: v for k, v in h.items() if k != "model"} for variant, h in histories.items()
    }
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    if store is not None and version is not None:
        manifest = {"format": 2, "datasets": manifests, "init_from": init_from}
        summary.update(_export(Path(store), robot, version, histories, norm, manifest, settings, torch_device,
                               set_default))
    return summary


def _starting_models(store: Path, robot: str, version: str, variants: Sequence[str]) -> dict[str, LoadedModel]:
    """The stored models `run_training(init_from=version)` starts its variants from: dual ← version, lstm ←
    version-lstm (the source-only ablation has no stored model and starts from random weights)."""
    from trajplan.runtime.model_store import load_model

    names = {"dual": version, "lstm": f"{version}-lstm"}
    starts = {v: load_model(store / robot / names[v], robot=robot) for v in variants if v in names}
    if not starts:
        raise ValueError(f"init_from {version}: none of the variants {list(variants)} has a stored model")
    for variant, loaded in starts.items():
        expected = VARIANTS[variant]
        if any(getattr(loaded.config, k) != v for k, v in expected.items()):
            raise ValueError(f"{loaded.directory} is not a {variant} model")
    # one run trains every variant on one normalisation
    if len({json.dumps(loaded.normalisation.to_dict(), sort_keys=True) for loaded in starts.values()}) > 1:
        raise ValueError(f"init_from {version}: its models were trained on different normalisations")
    return starts


def _export(
    store: Path, robot: str, version: str, histories: dict[str, dict[str, Any]], norm: Normalisation,
    manifest: dict[str, Any], settings: TrainSettings, device: torch.device, set_default: bool,
) -> dict[str, str]:
    """Save the trained dual model as store/<robot>/<version> (made the default with `set_default`) and a trained
    LSTM baseline as store/<robot>/<version>-lstm under the LSTM pointer; returns where they went."""
    from trajplan.runtime.model_store import LSTM_POINTER, save_model, set_default_version

    exported: dict[str, str] = {}
    if "dual" in histories:
        dual = histories["dual"]
        metrics = {
            "training": {
                "best_val_loss": dual["best_val"],
                "epochs": len(dual["epochs"]),
                "final": dual["epochs"][-1] if dual["epochs"] else None,
                "settings": asdict(settings),
                "device": str(device),
                "ablation_best_val_loss": histories.get("source_only", {}).get("best_val"),
            }
        }
        target = save_model(store, robot, version, dual["model"], norm, metrics, manifest)
        if set_default:
            set_default_version(store, robot, version)
        exported["exported"] = str(target)
    if "lstm" in histories:
        lstm = histories["lstm"]
        lstm_metrics = {"training": {"best_val_loss": lstm["best_val"], "epochs": len(lstm["epochs"]),
                                     "settings": asdict(settings), "device": str(device)}}
        lstm_version = f"{version}-lstm"
        save_model(store, robot, lstm_version, lstm["model"], norm, lstm_metrics, manifest)
        set_default_version(store, robot, lstm_version, pointer=LSTM_POINTER)
        exported["exported_lstm"] = str(store / robot / lstm_version)
    return exported
