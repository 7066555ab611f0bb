"""The dual-encoder model: shapes, masking, the shared time law, config parsing."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from trajplan.core.model import (
    N_TIMING_FEATURES,
    N_TOKEN_FEATURES,
    DualEncoderTransformer,
    ModelConfig,
    Normalisation,
    build_model,
    control_points,
    featurize,
    joint_shares,
    shared_time_law,
)
from trajplan.core.robot import load_profile

K = 6


@pytest.fixture(scope="module")
def norm() -> Normalisation:
    limits = load_profile("kinova_gen3_6dof").limits
    return Normalisation(
        value_mean=np.zeros(K), value_std=np.ones(K), step_std=np.full(K, 0.2),
        default_velocity=limits.velocity, default_acceleration=limits.acceleration, default_jerk=limits.jerk,
        coef_std=np.full(K, 0.05), log_duration_mean=1.0, log_duration_std=0.5,
    )


def _paths(lengths: list[int], seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [np.cumsum(rng.normal(scale=0.2, size=(n, K)), axis=0) for n in lengths]


def _batch(paths: list[np.ndarray], norm: Normalisation, weights: list[float] | None = None,
           with_prior: bool = False, timing: bool = False):
    limits = load_profile("kinova_gen3_6dof").limits
    lims = [(limits.velocity, limits.acceleration, limits.jerk)] * len(paths)
    return featurize(paths, weights or [0.5] * len(paths), lims, norm, with_prior=with_prior, timing=timing)


@pytest.mark.parametrize("context", [True, False], ids=["dual", "source_only"])
def test_forward_shapes(context: bool, norm: Normalisation) -> None:
    torch.manual_seed(0)
    model = DualEncoderTransformer(ModelConfig(context_encoder=context)).eval()
    batch = _batch(_paths([6, 11, 9]), norm)
    assert batch.tokens.shape == (3, K, 11, 3)  # padded to the longest in the batch, not to max_waypoints
    with torch.no_grad():
        out = model(batch)
    assert out["coef"].shape == (3, K, 11)
    assert out["share_logits"].shape == (3, K, 11)
    assert out["log_duration"].shape == (3, K)
    assert hasattr(model, "context") == context
    layer = torch.nn.TransformerDecoderLayer if context else torch.nn.TransformerEncoderLayer
    assert len(model.source) == 6 and all(isinstance(m, layer) for m in model.source)
    if context:
        assert len(model.context.layers) == 6
        assert model.context.layers[0].self_attn.num_heads == 8
        assert model.context.layers[0].self_attn.embed_dim == 32
    attentions = [m for m in model.modules() if isinstance(m, torch.nn.MultiheadAttention)]
    assert len(attentions) == (18 if context else 6) and all(m.dropout == 0.0 for m in attentions)
    assert {m.p for m in model.modules() if isinstance(m, torch.nn.Dropout)} == {0.1}


@pytest.mark.parametrize(
    "config",
    [ModelConfig(), ModelConfig(context_encoder=False), ModelConfig(architecture="lstm"),
     ModelConfig(n_context_layers=1, n_source_layers=1, n_heads=4, time_law_prior=True, timing_features=True)],
    ids=["dual", "source_only", "lstm", "small_timing"],
)
def test_padding_does_not_change_real_tokens(config: ModelConfig, norm: Normalisation) -> None:
    torch.manual_seed(1)
    model = build_model(config).eval()
    short, long = _paths([7, 30], seed=3)
    extras = {"with_prior": config.time_law_prior, "timing": config.timing_features}
    with torch.no_grad():
        alone = model(_batch([short], norm, [0.2], **extras))
        padded = model(_batch([short, long], norm, [0.2, 0.9], **extras))
    for key in ("coef", "share_logits"):
        torch.testing.assert_close(padded[key][0, :, :7], alone[key][0], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(padded["log_duration"][0], alone["log_duration"][0], atol=1e-5, rtol=1e-5)
    shares_alone, t_alone = shared_time_law(alone, torch.tensor([7]), norm)
    shares_padded, t_padded = shared_time_law(padded, torch.tensor([7, 30]), norm)
    torch.testing.assert_close(shares_padded[0, :7], shares_alone[0], atol=1e-6, rtol=1e-5)
    torch.testing.assert_close(t_padded[0], t_alone[0], atol=1e-5, rtol=1e-5)


def test_padding_values_are_ignored(norm: Normalisation) -> None:
    """Garbage in padded positions must not leak into real tokens."""
    torch.manual_seed(2)
    model = DualEncoderTransformer(ModelConfig()).eval()
    batch = _batch(_paths([5, 12]), norm)
    noisy = _batch(_paths([5, 12]), norm)
    noisy.tokens[0, :, 5:] = 1e3
    with torch.no_grad():
        a, b = model(batch), model(noisy)
    torch.testing.assert_close(a["coef"][0, :, :5], b["coef"][0, :, :5], atol=1e-5, rtol=1e-5)


def test_shared_time_law_is_a_distribution(norm: Normalisation) -> None:
    torch.manual_seed(0)
    model = DualEncoderTransformer(ModelConfig(n_context_layers=1, n_source_layers=1)).eval()
    batch = _batch(_paths([6, 10]), norm)
    with torch.no_grad():
        out = model(batch)
    per_joint = joint_shares(out, batch.lengths)
    assert torch.all(per_joint[0, :, 5:] == 0) and torch.all(per_joint[1, :, 9:] == 0)
    shares, duration = shared_time_law(out, batch.lengths, norm)
    torch.testing.assert_close(shares.sum(-1), torch.ones(2))
    assert torch.all(shares[0, :5] > 0) and torch.all(duration > 0)
    torch.testing.assert_close(shares, per_joint.mean(1))


def test_conditioning_changes_prediction(norm: Normalisation) -> None:
    torch.manual_seed(0)
    model = DualEncoderTransformer(ModelConfig(n_context_layers=1, n_source_layers=1)).eval()
    path = _paths([8])
    with torch.no_grad():
        a = model(_batch(path, norm, [0.1]))["log_duration"]
        b = model(_batch(path, norm, [0.9]))["log_duration"]
    assert not torch.allclose(a, b)


def test_too_long_is_refused(norm: Normalisation) -> None:
    model = DualEncoderTransformer(ModelConfig(max_waypoints=10, n_context_layers=1, n_source_layers=1))
    with pytest.raises(ValueError, match="at most 10"):
        model(_batch(_paths([11]), norm))


def test_featurize_steps(norm: Normalisation) -> None:
    path = _paths([4])[0]
    batch = _batch([path], norm)
    velocity = load_profile("kinova_gen3_6dof").limits.velocity
    step = np.diff(path, axis=0) / velocity / 0.2
    np.testing.assert_allclose(batch.tokens[0, :, 1:, 1].numpy(), step.T, rtol=1e-5)
    np.testing.assert_allclose(batch.tokens[0, :, :-1, 2].numpy(), step.T, rtol=1e-5)
    assert float(batch.tokens[0, :, 0, 1].abs().max()) == 0.0


def test_timing_features_by_hand(norm: Normalisation) -> None:
    """Each timing feature against its definition, computed here waypoint by waypoint and joint by joint."""
    path = _paths([5], seed=3)[0]
    limits = load_profile("kinova_gen3_6dof").limits
    v, a, j = limits.velocity, limits.acceleration, limits.jerk
    tokens = _batch([path], norm, timing=True).tokens[0].numpy()  # (K, I, 3 + 6)
    assert tokens.shape == (K, 5, N_TOKEN_FEATURES + N_TIMING_FEATURES)
    times = {}
    for i in range(4):
        for k in range(K):
            step = abs(path[i + 1, k] - path[i, k])
            times[i, k] = (step / v[k], (step / a[k]) ** 0.5, (step / j[k]) ** (1 / 3))
    interval = [max(max(times[i, k]) for k in range(K)) for i in range(4)]
    floor = 1e-3 * max(interval)
    mean = np.mean([np.log(t + floor) for t in interval])
    for i in range(4):
        for k in range(K):
            row = tokens[k, i, N_TOKEN_FEATURES:]
            log_t = np.log(interval[i] + floor)
            by_limit = [np.log(max(times[i, m][kind] for m in range(K)) + floor) - log_t for kind in range(3)]
            expected = [log_t - mean, *by_limit, np.log(max(times[i, k]) + floor) - log_t]
            np.testing.assert_allclose(row[:5], expected, rtol=1e-5, atol=1e-6)
    for i in (1, 2, 3):
        bend = max(((abs(path[i + 1, m] - 2 * path[i, m] + path[i - 1, m])) / a[m]) ** 0.5 for m in range(K))
        np.testing.assert_allclose(tokens[:, i, N_TOKEN_FEATURES + 5], np.log(bend + floor) - mean, rtol=1e-5,
                                   atol=1e-6)
    for i in (1, 2, 3):
        before, after = (path[i] - path[i - 1]) / v, (path[i + 1] - path[i]) / v
        cosine = float(before @ after) / (np.linalg.norm(before) * np.linalg.norm(after))
        np.testing.assert_allclose(tokens[:, i, N_TOKEN_FEATURES + 6], cosine, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(tokens[:, i, N_TOKEN_FEATURES + 5], tokens[0, i, N_TOKEN_FEATURES + 5])
    np.testing.assert_allclose(tokens[0, :4, N_TOKEN_FEATURES + 7], [1, 1 / 2, 1 / 3, 1 / 4], rtol=1e-6)
    np.testing.assert_allclose(tokens[0, :4, N_TOKEN_FEATURES + 8], [1 / 4, 1 / 3, 1 / 2, 1], rtol=1e-6)
    assert not tokens[:, 4, N_TOKEN_FEATURES:N_TOKEN_FEATURES + 5].any()  # no interval after the last waypoint
    assert not tokens[:, [0, 4], N_TOKEN_FEATURES + 5].any()  # no turn at the ends
    np.testing.assert_array_equal(tokens[:, [0, 4], N_TOKEN_FEATURES + 6], 1.0)


def test_control_points_rest_to_rest(norm: Normalisation) -> None:
    path = _paths([6])[0]
    coef = np.zeros((K, 6))
    points = control_points(coef, path, norm)
    assert points.shape == (10, K)
    np.testing.assert_array_equal(points[:3], np.repeat(path[:1], 3, axis=0))
    np.testing.assert_array_equal(points[-3:], np.repeat(path[-1:], 3, axis=0))
    np.testing.assert_array_equal(points[3:7], path[1:5])


def test_config_parsing() -> None:
    config = ModelConfig(context_encoder=False)
    assert ModelConfig.from_dict(config.to_dict()) == config
    with pytest.raises(ValueError, match="unknown"):
        ModelConfig.from_dict({**config.to_dict(), "extra": 1})
    with pytest.raises(ValueError, match="missing"):
        ModelConfig.from_dict({k: v for k, v in config.to_dict().items() if k != "d_model"})
    with pytest.raises(ValueError, match="d_model"):
        ModelConfig.from_dict({**config.to_dict(), "d_model": "32"})
    with pytest.raises(ValueError, match="divisible"):
        ModelConfig.from_dict({**config.to_dict(), "d_model": 30})
    # a config stored before `timing_features` existed reads as a model without them
    stored = {k: v for k, v in ModelConfig(timing_features=True).to_dict().items() if k != "timing_features"}
    assert ModelConfig.from_dict(stored).timing_features is False


@pytest.mark.parametrize("architecture", ["transformer", "lstm"])
def test_time_law_prior_starts_from_the_minimum_time_shape(architecture: str, norm: Normalisation) -> None:
    """With the knot head's output at zero, the prior model's time law is exactly the minimum-time shape."""
    from trajplan.core.warm_start import minimum_time_shape

    model = build_model(ModelConfig(architecture=architecture, time_law_prior=True)).eval()
    last = model.knot_head[-1]
    torch.nn.init.zeros_(last.weight)
    torch.nn.init.zeros_(last.bias)
    paths = _paths([7, 12], seed=5)
    limits = load_profile("kinova_gen3_6dof").limits
    with torch.no_grad():
        shares, _ = shared_time_law(model(_batch(paths, norm, with_prior=True)), torch.tensor([7, 12]), norm)
    for row, path in enumerate(paths):
        expected = minimum_time_shape(path, limits.velocity, limits.acceleration, limits.jerk)
        np.testing.assert_allclose(shares[row, : len(path) - 1].numpy(), expected / expected.sum(), rtol=1e-5)
        assert float(shares[row, len(path) - 1 :].abs().sum()) == 0.0
