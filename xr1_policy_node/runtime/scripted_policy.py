"""Scripted stand-in policies for runtime tests and benchmarks (no weights, deterministic).

Like LeRobot's MockPolicy: the runtime and node plumbing is exercised without a model; the
real model has its own tests and is used by the node tests. Names: ``wave`` (the waist and
torso follow a slow sine of the clock, so consecutive chunks agree: wall time, or the fake
time of an InlineWorker, so the fake-clock tests are repeatable), ``still`` (all zeros),
``nan_after:N`` / ``raise_after:N`` (wave, then NaN actions / an exception from call N on),
``nan_once:N`` (wave, NaN actions on call N only: a fault that a retry clears),
``sleep:S`` (wave, sleeping S seconds inside every call).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

HORIZON = 30
STEP_DT = 1.0 / 30.0
# Action layout v1 indices (ARCHITECTURE.md): waist_yaw and torso_lift joint deltas.
WAIST, TORSO = 17, 18


@dataclass
class ScriptedOutput:
    actions: np.ndarray
    timings: dict[str, float] = field(default_factory=dict)


class ScriptedPolicy:
    def __init__(self, action_dim: int, mode: str = "wave", after: int = 0,
                 sleep_s: float = 0.0, amplitude: float = 0.15, period_s: float = 4.0) -> None:
        self._d = action_dim
        self._mode, self._after, self._sleep = mode, after, sleep_s
        self._amp, self._w = amplitude, 2 * np.pi / period_s
        self.clock = time.time  # the wave's time base
        self.calls = 0

    def infer(self, observation, instruction: str, prefix: np.ndarray | None = None
              ) -> ScriptedOutput:
        t0 = time.perf_counter()
        self.calls += 1
        if self._sleep:
            time.sleep(self._sleep)
        if self._mode == "raise" and self.calls >= self._after:
            raise RuntimeError(f"scripted failure on call {self.calls}")
        a = np.zeros((HORIZON, self._d), dtype=np.float32)
        if self._mode != "still":
            t = self.clock()
            steps = t + STEP_DT * np.arange(1, HORIZON + 1)
            delta = self._amp * (np.sin(self._w * steps) - np.sin(self._w * t))
            a[:, WAIST] = delta
            a[:, TORSO] = 0.2 * delta
        if prefix is not None and len(prefix):
            # A well-trained model reproduces its clean prefix.
            a[: len(prefix)] = prefix[:HORIZON]
        if (self._mode == "nan" and self.calls >= self._after) or \
                (self._mode == "nanonce" and self.calls == self._after):
            a[:] = np.nan
        return ScriptedOutput(a, {"total": time.perf_counter() - t0})


def make_scripted_policy(name: str, desc) -> ScriptedPolicy:
    kind, _, arg = name.partition(":")
    d = int(desc.action_layout.dim)
    if kind in ("wave", "still"):
        return ScriptedPolicy(d, mode=kind)
    if kind in ("nan_after", "raise_after", "nan_once"):
        return ScriptedPolicy(d, mode=kind.replace("_after", "").replace("_", ""), after=int(arg or 1))
    if kind == "sleep":
        return ScriptedPolicy(d, sleep_s=float(arg))
    raise ValueError(f"unknown scripted policy {name!r}: expected wave, still, nan_after:N, "
                     f"nan_once:N, raise_after:N or sleep:S")
