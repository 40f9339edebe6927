"""Parameter counts of a config, built on the meta device (no memory, no init cost)."""

from __future__ import annotations

import torch

from .config import XR1Config
from .modeling import XR1Model


def _count(module: torch.nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())  # shared (tied) tensors counted once


def count_parameters(cfg: XR1Config) -> dict[str, int]:
    with torch.device("meta"):
        model = XR1Model(cfg)
    vision = _count(model.model.visual)
    vlm = _count(model.model) + (0 if model.tied else model.lm_head.weight.numel())
    return {
        "vlm": vlm,
        "vlm_vision": vision,
        "vlm_text": vlm - vision,
        "dit": _count(model.action_expert),
        "dit_layers": _count(model.action_expert.layers),
        "choice_head": 0 if model.choice_head is None else _count(model.choice_head),
        "total": _count(model),
    }
