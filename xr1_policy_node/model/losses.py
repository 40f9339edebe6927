"""Loss terms of L = L_flow + L_regression + lambda * L_NTP (paper eq. 1).

Masks are float tensors broadcastable to (B, H, D); a 0 removes an element from every mean.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F


def masked_mean(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    mask = mask.expand_as(x).to(x.dtype)
    return (x * mask).sum() / mask.sum().clamp_min(1.0)


def flow_loss(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean squared error of the DiT output against its target (velocity or sample), unmasked elements."""
    return masked_mean((pred.float() - target.float()).pow(2), mask)


@dataclass
class ChoiceLoss:
    wta: torch.Tensor  # L1 (mean absolute error) of the best candidate, batch mean
    score: torch.Tensor  # sum over k of (s_hat_k - s_k)^2, batch mean
    errors: torch.Tensor  # (B, K) s_k: each candidate's mean absolute error (the score targets)
    winner: torch.Tensor  # (B,) index of the best candidate


def choice_loss(cands: torch.Tensor, scores: torch.Tensor, target: torch.Tensor,
                mask: torch.Tensor) -> ChoiceLoss:
    """Winner-takes-all L1 on the best of K candidates + score regression onto their L1 errors.

    cands (B, K, H, D), scores (B, K), target (B, H, D), mask broadcastable to (B, H, D).
    The L1 is a mean over the unmasked elements of each sample, so scores stay O(1).
    """
    m = mask.expand_as(target).to(cands.dtype)[:, None]  # (B, 1, H, D)
    count = m.sum(dim=(2, 3)).clamp_min(1.0)  # (B, 1)
    errors = ((cands.float() - target[:, None].float()).abs() * m).sum(dim=(2, 3)) / count  # (B, K)
    winner = errors.detach().argmin(dim=1)
    wta = errors.gather(1, winner[:, None]).squeeze(1).mean()
    score = (scores.float() - errors.detach()).pow(2).sum(dim=1).mean()
    return ChoiceLoss(wta, score, errors.detach(), winner)


@dataclass
class ReleaseFlowLoss:
    mse: torch.Tensor  # error-weighted MSE of the DiT output (velocity or sample)
    fft: torch.Tensor  # weighted |rfft(pred) - rfft(target)| over time


def release_flow_loss(v_pred: torch.Tensor, v_target: torch.Tensor, mask: torch.Tensor,
                      weight: torch.Tensor, fft_excluded: list[int]) -> ReleaseFlowLoss:
    """The Xiaomi-Robotics-1 release's flow terms on the actions after the prefix, comparing
    the DiT output with its target (the velocity in the release; the chunk with
    flow_prediction "sample").

    weight (B, H', D) >= 0 is normalised to mean 1 over the unmasked elements and clamped to
    [0.5, 5]; the FFT term runs over the time axis for samples whose last step has a valid dim,
    leaves out `fft_excluded` dims (the base) and is weighted by each sample's mean weight.
    """
    pred, target = v_pred.float(), v_target.float()
    m = mask.bool().expand_as(pred)
    if not m.any():
        zero = (pred.sum() + target.sum()) * 0.0
        return ReleaseFlowLoss(zero, zero)
    w = weight.float().clone()
    w[m] = w[m] / w[m].mean().clamp_min(1e-12)
    w = w.clamp(0.5, 5.0)
    mse = ((pred - target).pow(2) * w)[m].mean()
    freq = (torch.fft.rfft(pred, dim=1) - torch.fft.rfft(target, dim=1)).abs()
    valid = m[:, -1].any(dim=1)
    if not valid.any():
        return ReleaseFlowLoss(mse, freq.sum() * 0.0)
    fmask = m[valid, : freq.shape[1]].clone()
    dims = [d for d in fft_excluded if d < fmask.shape[-1]]
    fmask[:, :, dims] = False
    fw = w.mean(dim=(1, 2)).view(-1, 1, 1)
    fft = (freq * fw)[valid][fmask].mean() if fmask.any() else freq.sum() * 0.0
    return ReleaseFlowLoss(mse, fft)


def ntp_loss(logits: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Next-token cross entropy; labels (B, L) aligned with the inputs, -100 ignored."""
    shift_logits = logits[:, :-1].float().reshape(-1, logits.shape[-1])
    shift_labels = labels[:, 1:].reshape(-1)
    return F.cross_entropy(shift_logits, shift_labels, ignore_index=-100)
