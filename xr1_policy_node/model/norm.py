"""Normalisation statistics that ship with a checkpoint (REFERENCE.md section 2).

State: its 1st / 99th percentiles map to [-1, 1]. Actions: per-step mean / std of shape (H, D).
With `release_state` (converted Xiaomi-Robotics-1 weights) the state is normalised as the release
does it: clipped to [-1, 1], and 0 wherever q99 <= q01 (dimensions the robot lacks); with
`release_actions` the actions are divided by std + 1e-6, as the release normalises its prefix.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_EPS = 1e-6  # floor for ranges and stds, so constant dimensions do not blow up


@dataclass(frozen=True)
class NormStats:
    state_q01: np.ndarray  # (S,) float32
    state_q99: np.ndarray  # (S,)
    action_mean: np.ndarray  # (H, D)
    action_std: np.ndarray  # (H, D)
    release_state: bool = False  # clip to [-1, 1], 0 where q99 <= q01 (the release's rule)
    release_actions: bool = False  # (a - mean) / (std + 1e-6), nothing zeroed (the release's rule)

    TENSORS = ("state_q01", "state_q99", "action_mean", "action_std")

    def __post_init__(self) -> None:
        for name in self.TENSORS:
            arr = np.asarray(getattr(self, name), dtype=np.float32)
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"norm stats {name} has non-finite values")
            object.__setattr__(self, name, arr)
        if self.state_q01.ndim != 1 or self.state_q01.shape != self.state_q99.shape:
            raise ValueError(f"state_q01/q99 must be (S,), got {self.state_q01.shape}, {self.state_q99.shape}")
        if self.action_mean.ndim != 2 or self.action_mean.shape != self.action_std.shape:
            raise ValueError(
                f"action_mean/std must be (H, D), got {self.action_mean.shape}, {self.action_std.shape}"
            )
        if np.any(self.state_q99 < self.state_q01):
            raise ValueError("state_q99 < state_q01 somewhere")
        if np.any(self.action_std < 0):
            raise ValueError("action_std is negative somewhere")

    def check_shapes(self, state_dim: int, chunk_size: int, action_dim: int, source: str = "norm stats") -> None:
        want = {"state_q01": (state_dim,), "state_q99": (state_dim,),
                "action_mean": (chunk_size, action_dim), "action_std": (chunk_size, action_dim)}
        for name, shape in want.items():
            if getattr(self, name).shape != shape:
                raise ValueError(f"{source}: tensor {name} has shape {getattr(self, name).shape}, config says {shape}")

    @classmethod
    def identity(cls, state_dim: int, chunk_size: int, action_dim: int) -> NormStats:
        return cls(-np.ones(state_dim), np.ones(state_dim), np.zeros((chunk_size, action_dim)),
                   np.ones((chunk_size, action_dim)))

    @classmethod
    def from_data(cls, states: np.ndarray, actions: np.ndarray) -> NormStats:
        """states (N, S), actions (N, H, D)."""
        return cls(np.quantile(states, 0.01, axis=0), np.quantile(states, 0.99, axis=0),
                   actions.mean(axis=0), actions.std(axis=0))

    def normalise_state(self, s: np.ndarray) -> np.ndarray:
        if self.release_state:
            span = self.state_q99 + _EPS - self.state_q01
            out = np.clip(2.0 * (s - self.state_q01) / span - 1.0, -1.0, 1.0)
            return np.where(self.state_q99 > self.state_q01, out, 0.0).astype(np.float32)
        span = np.maximum(self.state_q99 - self.state_q01, _EPS)
        return (2.0 * (s - self.state_q01) / span - 1.0).astype(np.float32)

    def normalise_actions(self, a: np.ndarray) -> np.ndarray:
        """a: (..., P, D) with P <= H, step i normalised by row i.

        A step and dimension the data never moved (std <= 1e-6) normalises to 0 whatever the
        value: a committed prefix re-expressed relative to a new state carries the joint's
        drift there (a waist held still moves by milliradians), and dividing that by the
        floor handed the model thousands where it had only ever seen 0.
        """
        p = a.shape[-2]
        out = (a - self.action_mean[:p]) / self.action_scale[:p]
        if self.release_actions:
            return out.astype(np.float32)
        return np.where(self.action_std[:p] > _EPS, out, 0.0).astype(np.float32)

    def denormalise_actions(self, a: np.ndarray) -> np.ndarray:
        p = a.shape[-2]
        return (a * self.action_scale[:p] + self.action_mean[:p]).astype(np.float32)

    @property
    def action_scale(self) -> np.ndarray:
        """(H, D) what one normalised action unit is in raw units: the std, floored (ours) or
        plus 1e-6 (the release's)."""
        if self.release_actions:
            return self.action_std + np.float32(_EPS)
        return np.maximum(self.action_std, _EPS)
