"""The training loss: every knot-loss form vanishes at the optimum's time law and grows away from it; the shared
form judges the joints' mean time law, as the planner gets it."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from trajplan.core.model import Batch
from trajplan.learn.train import Targets, loss_terms

K = 6


def _batch_and_targets(intervals: list[np.ndarray]) -> tuple[Batch, Targets]:
    count, longest = len(intervals), max(len(h) for h in intervals) + 1
    lengths = torch.tensor([len(h) + 1 for h in intervals])
    knots = torch.zeros(count, longest)
    knot_mask = torch.zeros(count, longest, dtype=torch.bool)
    log_shares = torch.zeros(count, longest)
    for b, h in enumerate(intervals):
        times = np.cumsum(h)
        knots[b, : len(h) - 1] = torch.tensor(times[:-1] / times[-1], dtype=torch.float32)
        knot_mask[b, : len(h) - 1] = True
        log_shares[b, : len(h)] = torch.tensor(np.log(h / times[-1]), dtype=torch.float32)
    batch = Batch(torch.zeros(count, K, longest, 3), lengths, torch.zeros(count, 1 + 3 * K))
    coef_mask = torch.ones(count, longest, dtype=torch.bool)
    targets = Targets(torch.zeros(count, K, longest), coef_mask, knots, knot_mask, torch.zeros(count), log_shares)
    return batch, targets


@pytest.mark.parametrize("knot_loss", ["positions", "log_intervals", "shared_log_intervals"])
def test_knot_loss_is_zero_at_the_optimum_and_positive_elsewhere(knot_loss: str) -> None:
    rng = np.random.default_rng(0)
    intervals = [rng.uniform(0.2, 2.0, size=n) for n in (5, 11, 3)]
    batch, targets = _batch_and_targets(intervals)
    longest = batch.tokens.shape[2]
    exact = torch.full((len(intervals), K, longest), -30.0)
    for b, h in enumerate(intervals):
        exact[b, :, : len(h)] = torch.tensor(np.log(h / h.sum()), dtype=torch.float32)
    outputs = {"coef": torch.zeros(len(intervals), K, longest), "log_duration": torch.zeros(len(intervals), K)}
    _, at_optimum = loss_terms(outputs | {"share_logits": exact}, batch, targets, knot_loss)
    _, uniform = loss_terms(outputs | {"share_logits": torch.zeros_like(exact)}, batch, targets, knot_loss)
    assert float(at_optimum) < 1e-5
    assert float(uniform) > 1e-2


def test_shared_loss_judges_the_joints_mean_time_law() -> None:
    """Joints whose shares are off in opposite directions, so that their mean is the optimum's, cost nothing in
    the shared form and do in the per-joint one; a common offset of the duration votes that cancels in their mean
    costs nothing either."""
    h = np.array([0.5, 1.0, 2.0, 0.5])
    batch, targets = _batch_and_targets([h])
    longest = batch.tokens.shape[2]
    shares = h / h.sum()
    delta = np.array([0.05, -0.05, 0.05, -0.05])
    logits = torch.full((1, K, longest), -30.0)
    for k in range(K):
        logits[0, k, : len(h)] = torch.tensor(np.log(shares + (delta if k % 2 else -delta)), dtype=torch.float32)
    votes = torch.tensor([[0.3, -0.3] * (K // 2)])
    outputs = {"coef": torch.zeros(1, K, longest), "share_logits": logits, "log_duration": votes}
    _, shared = loss_terms(outputs, batch, targets, "shared_log_intervals")
    _, per_joint = loss_terms(outputs, batch, targets, "log_intervals")
    assert float(shared) < 1e-5
    assert float(per_joint) > 0.1
