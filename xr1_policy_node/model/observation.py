"""Policy inputs and their validation: every bad input is a ValueError before any compute."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .config import XR1Config

MIN_IMAGE_SIDE = 16
MAX_ASPECT = 20.0


@dataclass(frozen=True)
class Observation:
    """images: uint8 (H, W, 3) RGB keyed ego / left_wrist / right_wrist; state: (S,)."""

    images: Mapping[str, np.ndarray]
    state: np.ndarray


def check_images(images: object, cfg: XR1Config) -> dict[str, np.ndarray]:
    if not isinstance(images, Mapping):
        raise ValueError(f"observation.images must be a dict, got {type(images).__name__}")
    want, got = set(cfg.cameras), set(images)
    if want != got:
        raise ValueError(
            f"observation.images has views {sorted(got)}, the policy needs exactly {sorted(want)}"
            f" (missing {sorted(want - got)}, unexpected {sorted(got - want)})"
        )
    out = {}
    for cam in cfg.cameras:
        img = images[cam]
        if not isinstance(img, np.ndarray):
            raise ValueError(f"image {cam!r} must be a numpy array, got {type(img).__name__}")
        if img.dtype != np.uint8:
            raise ValueError(f"image {cam!r} must be uint8, got {img.dtype}")
        if img.ndim != 3 or img.shape[2] != 3:
            raise ValueError(f"image {cam!r} must be (H, W, 3) RGB, got shape {img.shape}")
        h, w = img.shape[:2]
        if min(h, w) < MIN_IMAGE_SIDE or max(h, w) > cfg.max_image_side:
            raise ValueError(
                f"image {cam!r} is {h}x{w}; sides must be in [{MIN_IMAGE_SIDE}, {cfg.max_image_side}]"
            )
        if max(h, w) / min(h, w) > MAX_ASPECT:
            raise ValueError(f"image {cam!r} aspect ratio {max(h, w) / min(h, w):.1f} > {MAX_ASPECT}")
        out[cam] = np.ascontiguousarray(img)
    return out


def check_state(state: object, cfg: XR1Config) -> np.ndarray:
    if not isinstance(state, np.ndarray):
        raise ValueError(f"observation.state must be a numpy array, got {type(state).__name__}")
    if state.dtype.kind not in "fiu":
        raise ValueError(f"observation.state must be numeric, got dtype {state.dtype}")
    if state.shape != (cfg.state_dim,):
        raise ValueError(f"observation.state has shape {state.shape}, the policy needs ({cfg.state_dim},)")
    bad = ~np.isfinite(state)
    if bad.any():
        raise ValueError(f"observation.state has NaN/inf at indices {np.flatnonzero(bad).tolist()}")
    return state.astype(np.float32)


def check_prefix(prefix: object, cfg: XR1Config) -> np.ndarray | None:
    """Committed actions (P, D), denormalised, relative to this observation's state."""
    if prefix is None:
        return None
    if not isinstance(prefix, np.ndarray) or prefix.dtype.kind not in "fiu":
        raise ValueError(f"prefix must be a numeric numpy array, got {type(prefix).__name__}")
    if prefix.ndim != 2 or prefix.shape[1] != cfg.action_dim:
        raise ValueError(f"prefix has shape {prefix.shape}, expected (P, {cfg.action_dim})")
    if prefix.shape[0] > cfg.max_prefix:
        raise ValueError(
            f"prefix of {prefix.shape[0]} actions exceeds the trained budget max_prefix {cfg.max_prefix}"
        )
    if not np.all(np.isfinite(prefix)):
        raise ValueError("prefix has NaN/inf values")
    return None if prefix.shape[0] == 0 else prefix.astype(np.float32)


def check_observation(obs: object, cfg: XR1Config) -> tuple[dict[str, np.ndarray], np.ndarray]:
    if not isinstance(obs, Observation):
        raise ValueError(f"expected an Observation, got {type(obs).__name__}")
    return check_images(obs.images, cfg), check_state(obs.state, cfg)
