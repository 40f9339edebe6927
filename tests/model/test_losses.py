"""Loss numerics on hand-computed cases."""

from __future__ import annotations

import math

import torch

from xr1_policy_node.model.losses import choice_loss, flow_loss, masked_mean, ntp_loss


def test_wta_picks_the_closest_candidate_and_scores_regress_its_errors():
    target = torch.zeros(1, 2, 3)
    # candidate k is the constant c_k: its mean absolute error is |c_k|
    c = torch.tensor([0.5, -0.2, 1.0])
    cands = c.view(1, 3, 1, 1).expand(1, 3, 2, 3).clone().requires_grad_(True)
    scores = torch.tensor([[0.4, 0.0, 2.0]], requires_grad=True)
    out = choice_loss(cands, scores, target, torch.ones(1, 1, 3))
    assert out.winner.tolist() == [1]
    assert torch.allclose(out.errors, torch.tensor([[0.5, 0.2, 1.0]]))
    assert math.isclose(out.wta.item(), 0.2, rel_tol=1e-6)
    # (0.4-0.5)^2 + (0-0.2)^2 + (2-1)^2 = 0.01 + 0.04 + 1
    assert math.isclose(out.score.item(), 1.05, rel_tol=1e-6)
    (out.wta + out.score).backward()
    # only the winner gets the L1 gradient; scores do not push on the candidates
    assert torch.all(cands.grad[0, [0, 2]] == 0)
    assert torch.allclose(cands.grad[0, 1], torch.full((2, 3), -1.0 / 6))
    assert torch.allclose(scores.grad, torch.tensor([[2 * -0.1, 2 * -0.2, 2 * 1.0]]))


def test_wta_ignores_masked_dimensions():
    target = torch.zeros(2, 2, 3)
    cands = torch.zeros(2, 2, 2, 3)
    cands[:, 0, :, 2] = 10.0  # candidate 0 is only wrong in dimension 2...
    cands[:, 1, :, :2] = 0.3  # ...candidate 1 is a bit wrong in dimensions 0 and 1
    scores = torch.zeros(2, 2)
    full = choice_loss(cands, scores, target, torch.ones(1, 1, 3))
    assert full.winner.tolist() == [1, 1]
    masked = choice_loss(cands, scores, target, torch.tensor([[[1.0, 1.0, 0.0]]]))
    assert masked.winner.tolist() == [0, 0]  # ...which is masked out
    assert torch.allclose(masked.errors, torch.tensor([[0.0, 0.3], [0.0, 0.3]]))
    per_sample = torch.tensor([[[1.0, 1.0, 1.0]], [[1.0, 1.0, 0.0]]])  # (B, 1, D)
    mixed = choice_loss(cands, scores, target, per_sample)
    assert mixed.winner.tolist() == [1, 0]
    assert math.isclose(mixed.wta.item(), (0.2 + 0.0) / 2, rel_tol=1e-6)


def test_flow_loss_is_masked_mse():
    v = torch.tensor([[[1.0, 2.0], [3.0, 4.0]]])
    target = torch.zeros_like(v)
    assert math.isclose(flow_loss(v, target, torch.ones(1, 1, 2)).item(), (1 + 4 + 9 + 16) / 4)
    mask = torch.tensor([[[1.0], [0.0]]]) * torch.tensor([[[1.0, 0.0]]])
    assert math.isclose(flow_loss(v, target, mask).item(), 1.0)
    assert masked_mean(v, torch.zeros(1, 1, 1)).item() == 0.0  # nothing unmasked: no NaN


def test_ntp_loss_matches_hand_computed_cross_entropy():
    logits = torch.tensor([[[2.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 3.0]]])
    labels = torch.tensor([[-100, 1, -100]])  # only position 1 is a target, predicted at 0
    expected = -(0.0 - math.log(math.exp(2) + 1 + 1))
    assert math.isclose(ntp_loss(logits, labels).item(), expected, rel_tol=1e-6)
    labels = torch.tensor([[0, 1, 2]])
    e1 = -(0.0 - math.log(math.exp(2) + 2))
    e2 = -(0.0 - math.log(math.exp(1) + 2))
    assert math.isclose(ntp_loss(logits, labels).item(), (e1 + e2) / 2, rel_tol=1e-6)


def test_release_flow_loss_weights_and_excluded_dims():
    from xr1_policy_node.model.losses import release_flow_loss

    g = torch.Generator().manual_seed(0)
    pred, target = torch.randn(3, 24, 19, generator=g), torch.randn(3, 24, 19, generator=g)
    mask = torch.ones(3, 24, 19)
    ones = torch.ones_like(pred)
    base = release_flow_loss(pred, target, mask, ones, [14, 15, 16])
    assert torch.isclose(base.mse, (pred - target).pow(2).mean())
    moved = pred.clone()
    moved[:, :, 15] += 1.0  # an excluded (base) dim: the MSE sees it, the FFT term does not
    other = release_flow_loss(moved, target, mask, ones, [14, 15, 16])
    assert other.mse > base.mse and torch.isclose(other.fft, base.fft)
    # a uniform weight is normalised away; the clamp bounds any element's weight to [0.5, 5]
    assert torch.isclose(release_flow_loss(pred, target, mask, 7 * ones, [14]).mse, base.mse)
    spiky = ones.clone()
    spiky[0, 0, 0] = 1e6
    assert release_flow_loss(pred, target, mask, spiky, [14]).mse < 5 * base.mse + 1e-6
