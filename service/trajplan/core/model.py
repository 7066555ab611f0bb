"""The dual-encoder transformer warm-start model (torch module) and the features it reads.

Architecture (paper "Proposed Method", "Training Configs"), for a path of I waypoints of a K-joint arm:

- one *item* per joint k: the source sequence is joint k's I values; the context sequence has one token per
  waypoint holding the other K − 1 joints' values there (I tokens, as the paper's context output
  𝒪_c ∈ ℝ^{L×D}; an earlier version concatenated the other joints into (K − 1)·I tokens, which made the context
  attention 25× dearer: 17 s per 32-path training step on this CPU, against about 1 s now);
- embedding: each token's features (below) → D = 32 by a linear layer, plus a sinusoidal positional encoding of
  the waypoint index, plus a learned embedding of which joint the token belongs to, plus an embedding of the
  request's conditioning vector (jerk weight λ and the limits in force);
- context encoder: N_c `torch.nn.TransformerEncoderLayer`s (self-attention + FFN, residual + LayerNorm each);
- source encoder: N_s `torch.nn.TransformerDecoderLayer`s without a causal mask: self-attention over the source
  tokens, attention into the context encoder's output, FFN, residual + LayerNorm each. In the ablation
  (`context_encoder=False`, the paper's "source encoder only") the source layers are TransformerEncoderLayers;
- two two-layer heads (Linear → ReLU → Linear) on the source encoder's output: the B-spline coefficients and
  the knot vector.

Variable length: a batch is padded to its longest path, and key padding masks keep padded tokens out of every
attention, so the outputs for real tokens do not depend on the padding (in eval mode). Inside the transformer a
batch shorter than `MIN_ATTENTION_ROW` tokens is padded further (masked the same way) for the CPU softmax's
sake; the outputs are cut back to the batch's length.

Token features (deviation from the paper, which embeds the bare value): the joint value normalised by the
training set's per-joint mean and spread, and the steps to the previous and next waypoint divided by the joint's
velocity limit (zero at the path ends). The time law depends on the steps, not on the absolute angles, and a
step over a velocity limit is a time; giving it to the embedding saves the model from learning a difference.
With `timing_features` (v2 on) every token also carries `N_TIMING_FEATURES` more (`timing_features`):
the interval's minimum time and which limit and joint set it, the turn at the waypoint and the distance to either
end. A ridge regression on such features alone took the interval shape error from the heuristic's 0.315 to 0.195
(bench/RESULTS.md, session 9); the paper's three let a small model reach 0.30, these nine 0.14.

Conditioning: c = (λ, log(v_k / v̄_k), log(a_k / ā_k), log(j_k / j̄_k) for k = 1..K), the limits relative to the
profile's defaults v̄, ā, j̄; a linear layer maps c to D and is added to every token, so one model serves every
jerk weight and limit override seen in training.

Outputs, per item (joint k) and token i:

- coefficients: the quintic's control points c_0..c_{I+3}. The first three equal the first waypoint and the
  last three the last one (rest-to-rest interpolation), so only c_3..c_I are free; token i = 1..I−2 predicts
  (c_{i+2} − q_i) / σ_k, the control point next to its waypoint as a normalised offset from it. The end tokens
  predict nothing (masked in the loss).
- knots: two numbers per token: a logit u_{k,i} for the share of interval i (waypoint i → i + 1, tokens
  0..I−2) and a log-duration vote d_{k,i}. Joint k's time law is p_k = softmax_i(u_k) over the real intervals
  and log T_k = mean_i(d_{k,i}) (de-normalised with the training set's log-duration mean and spread); its
  normalised interior knots are cumsum(p_k)[:-1], the knot vector divided by T.

One shared time law: every joint's item is trained against the same knot vector (as in the paper, each data
item carries the trajectory's knots). At inference the joints' predictions are averaged: p = mean_k p_k (a
mean of points of the simplex, so still positive and summing to 1) and log T = mean_k log T_k. The intervals
are h = T·p (I − 1,) [s]; the knot vector is [0]*6 + cumsum(h)[:-1] + [T]*6.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np
import torch
from torch import nn

from trajplan.core.warm_start import minimum_time_shape

N_TOKEN_FEATURES = 3
N_TIMING_FEATURES = 9
# Shorter sequences are padded (and masked) to this many tokens inside the transformer: torch's CPU softmax,
# which every attention runs over its key rows, is about 10x slower per row for rows shorter than 16 (measured
# with AVX-512, torch 2.13: 3.9 ms for 18,432 rows of 12, 0.41 ms for rows of 16, 0.72 ms for rows of 18).
MIN_ATTENTION_ROW = 16
ARCHITECTURES = ("transformer", "lstm")


@dataclass(frozen=True)
class ModelConfig:
    """Hyper-parameters of the dual-encoder model; the paper's values are the defaults."""

    dof: int = 6
    max_waypoints: int = 48
    d_model: int = 32
    n_heads: int = 8
    n_context_layers: int = 6
    n_source_layers: int = 6
    ffn_dim: int = 128
    head_hidden: int = 64
    dropout: float = 0.1  # on the embeddings' residual paths and in the feed-forward blocks, as torch's layers do
    # on the attention probabilities: off, because on this CPU their dropout masks (B·K·heads·I² draws per layer)
    # took about a third of a training step
    attention_dropout: float = 0.0
    # add log(minimum-time shares) (`core.warm_start.minimum_time_shape`) to the interval logits, so the time law
    # is learned as a correction to that heuristic shape instead of from nothing
    time_law_prior: bool = False
    # add `N_TIMING_FEATURES` timing features to every token (`timing_features`): the interval's minimum time and
    # which limit and joint set it, the turn at the waypoint (its size and cosine), the distance to either end
    timing_features: bool = False
    context_encoder: bool = True
    architecture: str = "transformer"  # or "lstm": the LSTM baseline (`LSTMWarmStart`)
    lstm_layers: int = 2

    @property
    def n_condition(self) -> int:
        return 1 + 3 * self.dof

    @property
    def n_token_features(self) -> int:
        return token_feature_count(self.timing_features)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ModelConfig:
        """Build from a dict; raises ValueError on unknown or missing keys or wrong types."""
        names = {f.name: f for f in fields(cls)}
        data = {**_ADDED_FIELDS, **data}
        unknown = set(data) - set(names)
        if unknown:
            raise ValueError(f"unknown model config keys: {sorted(unknown)}")
        missing = set(names) - set(data)
        if missing:
            raise ValueError(f"missing model config keys: {sorted(missing)}")
        values: dict[str, Any] = {}
        for name, value in data.items():
            expected = type(getattr(cls(), name))
            if expected is float and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)
            if type(value) is not expected:
                raise ValueError(f"model config {name}: expected {expected.__name__}, got {value!r}")
            values[name] = value
        config = cls(**values)
        if config.d_model % config.n_heads:
            raise ValueError(f"d_model {config.d_model} is not divisible by n_heads {config.n_heads}")
        if config.architecture not in ARCHITECTURES:
            raise ValueError(f"model config architecture {config.architecture!r} is not one of {ARCHITECTURES}")
        if config.dof < 2 or config.max_waypoints < 2:
            raise ValueError("model config needs dof ≥ 2 and max_waypoints ≥ 2")
        return config


# ModelConfig fields added after the first stored models, with the value that keeps those models' behaviour
_ADDED_FIELDS: dict[str, Any] = {"timing_features": False}


@dataclass(frozen=True)
class Normalisation:
    """Statistics of the training set that scale inputs and targets.

    value_mean, value_std: (K,) [rad] per-joint waypoint values; step_std: (K,) [s] per-joint |Δq| / v;
    default_velocity/acceleration/jerk: (K,) the profile limits the conditioning is relative to;
    coef_std: (K,) [rad] of the control-point offsets c_{i+2} − q_i; log_duration_mean/std: of log T [log s].
    """

    value_mean: np.ndarray
    value_std: np.ndarray
    step_std: np.ndarray
    default_velocity: np.ndarray
    default_acceleration: np.ndarray
    default_jerk: np.ndarray
    coef_std: np.ndarray
    log_duration_mean: float
    log_duration_std: float
    extra: dict[str, Any] = field(default_factory=dict)

    ARRAYS = (
        "value_mean",
        "value_std",
        "step_std",
        "default_velocity",
        "default_acceleration",
        "default_jerk",
        "coef_std",
    )

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {name: np.asarray(getattr(self, name)).tolist() for name in self.ARRAYS}
        out["log_duration_mean"] = float(self.log_duration_mean)
        out["log_duration_std"] = float(self.log_duration_std)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any], dof: int) -> Normalisation:
        """Parse and check: every array (dof,), finite, spreads positive; raises ValueError otherwise."""
        expected = set(cls.ARRAYS) | {"log_duration_mean", "log_duration_std"}
        if set(data) != expected:
            raise ValueError(f"normalisation keys differ: missing {sorted(expected - set(data))}, "
                             f"unknown {sorted(set(data) - expected)}")
        arrays: dict[str, Any] = {}
        for name in cls.ARRAYS:
            array = np.asarray(data[name], dtype=float)
            if array.shape != (dof,) or not np.all(np.isfinite(array)):
                raise ValueError(f"normalisation {name}: expected {dof} finite numbers, got {data[name]!r}")
            if name != "value_mean" and not np.all(array > 0):
                raise ValueError(f"normalisation {name}: must be positive, got {data[name]!r}")
            arrays[name] = array
        mean, std = float(data["log_duration_mean"]), float(data["log_duration_std"])
        if not (math.isfinite(mean) and math.isfinite(std) and std > 0):
            raise ValueError("normalisation log_duration_mean/std must be finite, std positive")
        return cls(**arrays, log_duration_mean=mean, log_duration_std=std)


@dataclass
class Batch:
    """Model inputs for B paths padded to the longest, I_pad waypoints.

    tokens: (B, K, I_pad, 3) features; lengths: (B,) waypoints per path; condition: (B, 1 + 3K);
    prior: (B, I_pad) log of the minimum-time interval shares (token i ↔ interval i, 0 past the last interval),
    only for a model with `time_law_prior` (None otherwise).
    """

    tokens: torch.Tensor
    lengths: torch.Tensor
    condition: torch.Tensor
    prior: torch.Tensor | None = None

    def to(self, device: torch.device | str) -> Batch:
        prior = self.prior.to(device) if self.prior is not None else None
        return Batch(self.tokens.to(device), self.lengths.to(device), self.condition.to(device), prior)

    def graph_inputs(self) -> tuple[torch.Tensor, ...]:
        """`InferenceGraph`'s inputs, in its order: tokens, lengths, condition and the prior where there is one."""
        inputs = (self.tokens, self.lengths, self.condition)
        return inputs if self.prior is None else (*inputs, self.prior)

    @property
    def padding(self) -> torch.Tensor:
        """(B, I_pad) bool, True at padded waypoints."""
        index = torch.arange(self.tokens.shape[2], device=self.tokens.device)
        return index[None, :] >= self.lengths[:, None]


def featurize(
    waypoints: Sequence[np.ndarray],
    jerk_weights: Sequence[float],
    limits: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]],
    norm: Normalisation,
    with_prior: bool = False,
    timing: bool = False,
    min_length: int = 0,
) -> Batch:
    """Build a batch. waypoints: per path (I_b, K) [rad]; jerk_weights: λ per path; limits: per path
    (velocity, acceleration, jerk), each (K,). Pads to the longest path in the batch, and to at least
    `min_length` tokens. `with_prior`: also the time-law prior (for a model with `time_law_prior`); `timing`: the
    `timing_features` too (for a model with `timing_features`)."""
    count = len(waypoints)
    dof = norm.value_mean.shape[0]
    longest = max(min_length, *(int(w.shape[0]) for w in waypoints))
    tokens = np.zeros((count, dof, longest, token_feature_count(timing)), dtype=np.float32)
    condition = np.zeros((count, 1 + 3 * dof), dtype=np.float32)
    prior = np.zeros((count, longest), dtype=np.float32)
    lengths = np.zeros(count, dtype=np.int64)
    for b, (way, lam, (vel, acc, jerk)) in enumerate(zip(waypoints, jerk_weights, limits, strict=True)):
        way = np.asarray(way, dtype=float)
        n = way.shape[0]
        lengths[b] = n
        step = np.diff(way, axis=0) / np.asarray(vel)[None, :] / norm.step_std[None, :]  # (I − 1, K)
        tokens[b, :, :n, 0] = ((way - norm.value_mean) / norm.value_std).T
        tokens[b, :, 1:n, 1] = step.T
        tokens[b, :, : n - 1, 2] = step.T
        condition[b, 0] = lam
        condition[b, 1 : 1 + dof] = np.log(np.asarray(vel) / norm.default_velocity)
        condition[b, 1 + dof : 1 + 2 * dof] = np.log(np.asarray(acc) / norm.default_acceleration)
        condition[b, 1 + 2 * dof :] = np.log(np.asarray(jerk) / norm.default_jerk)
        if timing and n > 1:
            tokens[b, :, :n, N_TOKEN_FEATURES:] = timing_features(way, np.asarray(vel), np.asarray(acc),
                                                                   np.asarray(jerk)).transpose(1, 0, 2)
        if with_prior and n > 1:
            shape = minimum_time_shape(way, np.asarray(vel), np.asarray(acc), np.asarray(jerk))
            prior[b, : n - 1] = np.log(shape / shape.sum())
    return Batch(torch.from_numpy(tokens), torch.from_numpy(lengths), torch.from_numpy(condition),
                 torch.from_numpy(prior) if with_prior else None)


def token_feature_count(timing: bool) -> int:
    """Features per token: the three basic ones, and the timing features with `timing`."""
    return N_TOKEN_FEATURES + (N_TIMING_FEATURES if timing else 0)


def timing_features(
    waypoints: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray, jerk: np.ndarray
) -> np.ndarray:
    """(I, K, N_TIMING_FEATURES) per waypoint i and joint k, about the interval i → i + 1 (zero at the last
    waypoint) unless said otherwise; times are logs [log s]:

    0. the interval's minimum time t_i (`warm_start.minimum_time_shape`'s slowest joint and limit) less the
       path's mean log t;
    1–3. what the velocity, acceleration and jerk limit alone make of it, each over t_i (≤ 0: which limit sets it);
    4. joint k's own time over t_i (≤ 0: which joint sets it);
    5. the turn at waypoint i, sqrt(max_k |Δ²q_k| / a_k), less the mean log t (0 at the ends);
    6. the cosine of the angle the path turns by at waypoint i, between the limit-scaled steps before and after it
       (1 at the ends: straight on);
    7–8. 1 / (1 + the intervals between interval i and the first, resp. the last one): the rest-to-rest ends,
       which stretch the intervals next to them.

    The time law depends on these through max, sqrt and cbrt of the steps and on the distance to the ends, which
    a small network would otherwise have to learn. waypoints (I, K) [rad]; limits (K,)."""
    step = np.abs(np.diff(waypoints, axis=0))  # (I − 1, K)
    by_limit = np.stack([step / velocity, np.sqrt(step / acceleration), np.cbrt(step / jerk)])  # (3, I − 1, K)
    per_joint = by_limit.max(axis=0)  # (I − 1, K)
    interval = per_joint.max(axis=1)  # (I − 1,)
    floor = 1e-3 * max(float(interval.max()), 1e-9)
    log_interval = np.log(interval + floor)
    mean = log_interval.mean()
    n, dof = waypoints.shape
    turn = np.zeros(n)
    cosine = np.ones(n)
    if n > 2:
        bend = np.abs(waypoints[2:] - 2 * waypoints[1:-1] + waypoints[:-2])
        turn[1:-1] = np.log(np.sqrt(bend / acceleration).max(axis=1) + floor) - mean
        scaled_step = np.diff(waypoints, axis=0) / velocity
        norms = np.linalg.norm(scaled_step, axis=1)
        dots = np.einsum("ik,ik->i", scaled_step[:-1], scaled_step[1:])
        cosine[1:-1] = np.where(norms[:-1] * norms[1:] > 0, dots / np.maximum(norms[:-1] * norms[1:], 1e-300), 1.0)
    features = np.zeros((n, dof, N_TIMING_FEATURES))
    features[:-1, :, 0] = (log_interval - mean)[:, None]
    for kind in range(3):
        features[:-1, :, 1 + kind] = (np.log(by_limit[kind].max(axis=1) + floor) - log_interval)[:, None]
    features[:-1, :, 4] = np.log(per_joint + floor) - log_interval[:, None]
    features[:, :, 5] = turn[:, None]
    features[:, :, 6] = cosine[:, None]
    index = np.arange(n - 1)
    features[:-1, :, 7] = (1.0 / (1.0 + index))[:, None]
    features[:-1, :, 8] = (1.0 / (1.0 + index[::-1]))[:, None]
    return features


def _padded(length: int) -> int:
    return max(length, MIN_ATTENTION_ROW)


def sinusoidal_encoding(length: int, dim: int) -> torch.Tensor:
    """(length, dim) positional encoding of Vaswani et al."""
    position = torch.arange(length, dtype=torch.float32)[:, None]
    rate = torch.exp(torch.arange(0, dim, 2, dtype=torch.float32) * (-math.log(10000.0) / dim))
    table = torch.zeros(length, dim)
    table[:, 0::2] = torch.sin(position * rate)
    table[:, 1::2] = torch.cos(position * rate[: dim // 2])
    return table


def _head(config: ModelConfig, outputs: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(config.d_model, config.head_hidden), nn.ReLU(), nn.Linear(config.head_hidden, outputs)
    )


class DualEncoderTransformer(nn.Module):
    """The warm-start model. `forward(batch)` → dict of raw outputs, each per path, joint and waypoint:

    coef: (B, K, I_pad) normalised control-point offsets; share_logits: (B, K, I_pad) interval logits (token i
    ↔ interval i; the last real token's and padded ones are masked); log_duration: (B, K) normalised log T_k.
    """

    positional: torch.Tensor
    others: torch.Tensor

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        d = config.d_model
        self.embed = nn.Linear(config.n_token_features, d)
        self.context_embed = nn.Linear(config.n_token_features * (config.dof - 1), d)
        self.joint_embed = nn.Embedding(config.dof, d)
        self.condition_embed = nn.Linear(config.n_condition, d)
        self.register_buffer("positional", sinusoidal_encoding(_padded(config.max_waypoints), d), persistent=False)
        layer_args: dict[str, Any] = {
            "d_model": d,
            "nhead": config.n_heads,
            "dim_feedforward": config.ffn_dim,
            "dropout": config.dropout,
            "batch_first": True,
        }
        self.source: nn.ModuleList
        if config.context_encoder:
            self.context = nn.TransformerEncoder(
                nn.TransformerEncoderLayer(**layer_args),
                config.n_context_layers,
                enable_nested_tensor=False,
            )
            self.source = nn.ModuleList(
                [nn.TransformerDecoderLayer(**layer_args) for _ in range(config.n_source_layers)]
            )
        else:
            self.source = nn.ModuleList(
                [nn.TransformerEncoderLayer(**layer_args) for _ in range(config.n_source_layers)]
            )
        for module in self.modules():
            if isinstance(module, nn.MultiheadAttention):
                module.dropout = config.attention_dropout
        self.coef_head = _head(config, 1)
        self.knot_head = _head(config, 2)
        # item k's context joints, (K, K − 1): every joint but k
        self.register_buffer(
            "others", torch.tensor([[j for j in range(config.dof) if j != k] for k in range(config.dof)]),
            persistent=False,
        )

    def forward(self, batch: Batch) -> dict[str, torch.Tensor]:
        # torch's MHA "fast path" (taken in eval mode) uses a masked-softmax kernel that is 2–5× slower on CPU
        # with key padding masks and head dimension 4 than the regular path; both compute the same function.
        fastpath = torch.backends.mha.get_fastpath_enabled()
        torch.backends.mha.set_fastpath_enabled(False)
        try:
            return self._forward(batch)
        finally:
            torch.backends.mha.set_fastpath_enabled(fastpath)

    def _forward(self, batch: Batch) -> dict[str, torch.Tensor]:
        config = self.config
        tokens = batch.tokens
        count, dof, longest, _ = tokens.shape
        if dof != config.dof:
            raise ValueError(f"batch has {dof} joints, the model {config.dof}")
        # A batch padded to MIN_ATTENTION_ROW may hold more tokens than max_waypoints; the paths may not. (The
        # exporter traces no data-dependent check: the graph's length dimension is bounded instead.)
        most = config.max_waypoints
        if longest > _padded(most) or (not torch.compiler.is_exporting() and int(batch.lengths.max()) > most):
            raise ValueError(f"batch has {int(batch.lengths.max())} waypoints, the model at most {most}")
        padding = batch.padding  # (B, I)
        real_longest, longest = longest, _padded(longest)
        if longest > real_longest:
            tokens = nn.functional.pad(tokens, (0, 0, 0, longest - real_longest))
            padding = nn.functional.pad(padding, (0, longest - real_longest), value=True)
        condition = self.condition_embed(batch.condition)[:, None, None]
        # (B, K, I, D): every joint's tokens embedded once, then reused as source and as context.
        embedded = (
            self.embed(tokens)
            + self.positional[:longest][None, None]
            + self.joint_embed.weight[None, :, None]  # joint k's embedding, row k
            + condition
        )
        source = embedded.reshape(count * dof, longest, -1)
        source_padding = padding[:, None].expand(count, dof, longest).reshape(count * dof, longest)
        if config.context_encoder:
            # Item (b, k)'s context: at each waypoint one token of the joints j ≠ k's features.
            other_tokens = tokens[:, self.others]  # (B, K, K − 1, I, F)
            other_tokens = other_tokens.permute(0, 1, 3, 2, 4).reshape(count, dof, longest, -1)
            context = (
                self.context_embed(other_tokens) + self.positional[:longest][None, None] + condition
            ).reshape(count * dof, longest, -1)
            context_padding = source_padding
            memory = context
            for encoder in self.context.layers:  # the layers of the TransformerEncoder (no final norm)
                memory = encoder(memory, src_key_padding_mask=context_padding)
            hidden = source
            for layer in self.source:
                hidden = layer(
                    hidden,
                    memory,
                    tgt_key_padding_mask=source_padding,
                    memory_key_padding_mask=context_padding,
                )
        else:
            hidden = source
            for layer in self.source:
                hidden = layer(hidden, src_key_padding_mask=source_padding)
        coef = self.coef_head(hidden).reshape(count, dof, longest)[..., :real_longest]
        knots = self.knot_head(hidden).reshape(count, dof, longest, 2)[:, :, :real_longest]
        return _outputs(config, batch, coef, knots)


class LSTMWarmStart(nn.Module):
    """The LSTM baseline (the paper's LSTM+SQP comparison): the same inputs and outputs as the transformer.

    Each waypoint is one token holding every joint's features plus the conditioning vector; a bidirectional
    `torch.nn.LSTM` (`lstm_layers` layers, hidden size D) reads the path, packed to each path's length so
    padding cannot reach the real tokens; two two-layer heads give, per token, every joint's coefficient offset
    and interval logit and log-duration vote. `forward(batch)` returns the dict `DualEncoderTransformer` does.
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        d = config.d_model
        self.embed = nn.Linear(config.n_token_features * config.dof, d)
        self.condition_embed = nn.Linear(config.n_condition, d)
        self.lstm = nn.LSTM(
            d, d, num_layers=config.lstm_layers, batch_first=True, bidirectional=True,
            dropout=config.dropout if config.lstm_layers > 1 else 0.0,
        )
        self.coef_head = nn.Sequential(
            nn.Linear(2 * d, config.head_hidden), nn.ReLU(), nn.Linear(config.head_hidden, config.dof)
        )
        self.knot_head = nn.Sequential(
            nn.Linear(2 * d, config.head_hidden), nn.ReLU(), nn.Linear(config.head_hidden, 2 * config.dof)
        )

    def forward(self, batch: Batch) -> dict[str, torch.Tensor]:
        tokens = batch.tokens
        count, dof, longest, _ = tokens.shape
        if dof != self.config.dof:
            raise ValueError(f"batch has {dof} joints, the model {self.config.dof}")
        if longest > self.config.max_waypoints:
            raise ValueError(f"batch has {longest} waypoints, the model at most {self.config.max_waypoints}")
        per_waypoint = tokens.permute(0, 2, 1, 3).reshape(count, longest, -1)  # (B, I, K·F)
        embedded = self.embed(per_waypoint) + self.condition_embed(batch.condition)[:, None]
        packed = nn.utils.rnn.pack_padded_sequence(
            embedded, batch.lengths.cpu(), batch_first=True, enforce_sorted=False
        )
        hidden, _ = self.lstm(packed)
        hidden, _ = nn.utils.rnn.pad_packed_sequence(hidden, batch_first=True, total_length=longest)
        coef = self.coef_head(hidden).permute(0, 2, 1)  # (B, K, I)
        knots = self.knot_head(hidden).reshape(count, longest, dof, 2).permute(0, 2, 1, 3)
        return _outputs(self.config, batch, coef, knots)


def _outputs(config: ModelConfig, batch: Batch, coef: torch.Tensor, knots: torch.Tensor) -> dict[str, torch.Tensor]:
    """The models' output dict from the heads' coef (B, K, I) and knots (B, K, I, 2)."""
    real = (~batch.padding)[:, None, :].float()  # (B, 1, I)
    log_duration = (knots[..., 1] * real).sum(-1) / real.sum(-1)
    logits = knots[..., 0]
    if config.time_law_prior:
        if batch.prior is None:
            raise ValueError("this model adds the time-law prior: build its batches with featurize(with_prior=True)")
        logits = logits + batch.prior[:, None, :]
    return {"coef": coef, "share_logits": logits, "log_duration": log_duration}


WarmStartModel = DualEncoderTransformer | LSTMWarmStart


class InferenceGraph(nn.Module):
    """A model and the shared time law as one function of tensors: what a stored ONNX graph of the model
    computes (`runtime.model_store.export_graph`).

    Inputs: tokens (B, K, I_pad, F), lengths (B,) int64, condition (B, 1 + 3K) and, for a model with
    `time_law_prior`, prior (B, I_pad); I_pad ≥ MIN_ATTENTION_ROW (`featurize(min_length=MIN_ATTENTION_ROW)`),
    so the graph holds no padding of its own. Outputs: coef, share_logits (B, K, I_pad), log_duration (B, K)
    (as the model's dict), then the shared time law's shares (B, I_pad) and duration (B,) [s].
    """

    def __init__(self, model: WarmStartModel, norm: Normalisation) -> None:
        super().__init__()
        self.model = model
        self.norm = norm

    def forward(
        self, tokens: torch.Tensor, lengths: torch.Tensor, condition: torch.Tensor, prior: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, ...]:
        batch = Batch(tokens, lengths, condition, prior)
        outputs = self.model(batch)
        shares, duration = shared_time_law(outputs, lengths, self.norm)
        return outputs["coef"], outputs["share_logits"], outputs["log_duration"], shares, duration


def build_model(config: ModelConfig) -> WarmStartModel:
    """The module `config.architecture` names: "transformer" (the dual encoder) or "lstm" (the baseline)."""
    if config.architecture == "lstm":
        return LSTMWarmStart(config)
    return DualEncoderTransformer(config)


def interval_mask(lengths: torch.Tensor, longest: int) -> torch.Tensor:
    """(B, I_pad) bool, True at real intervals: token i < I_b − 1."""
    index = torch.arange(longest, device=lengths.device)
    return index[None, :] < (lengths[:, None] - 1)


def joint_shares(outputs: dict[str, torch.Tensor], lengths: torch.Tensor) -> torch.Tensor:
    """Per-joint interval shares p_k (B, K, I_pad): a softmax over the real intervals, zero elsewhere."""
    logits = outputs["share_logits"]
    mask = interval_mask(lengths, logits.shape[-1])[:, None, :]
    return torch.softmax(logits.masked_fill(~mask, float("-inf")), dim=-1).masked_fill(~mask, 0.0)


def shared_time_law(
    outputs: dict[str, torch.Tensor], lengths: torch.Tensor, norm: Normalisation
) -> tuple[torch.Tensor, torch.Tensor]:
    """The joints' shared time law: shares p = mean_k p_k (B, I_pad) and duration T = exp(mean_k log T_k) (B,)
    [s]. Intervals are T·p over the first I_b − 1 entries."""
    shares = joint_shares(outputs, lengths).mean(dim=1)
    log_t = outputs["log_duration"].mean(dim=1) * norm.log_duration_std + norm.log_duration_mean
    return shares, torch.exp(log_t)


def control_points(
    coef: np.ndarray, waypoints: np.ndarray, norm: Normalisation
) -> np.ndarray:
    """Control points (I + 4, K) [rad] from one path's coefficient output coef (K, ≥ I) and waypoints (I, K)."""
    n = waypoints.shape[0]
    offsets = coef[:, 1 : n - 1].T * norm.coef_std[None, :]
    first, last = waypoints[:1], waypoints[-1:]
    return np.concatenate([first, first, first, waypoints[1:-1] + offsets, last, last, last])


def parameter_count(model: nn.Module) -> int:
    return int(sum(p.numel() for p in model.parameters()))
