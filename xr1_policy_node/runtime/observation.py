"""Observation assembly: latest frame per camera + latest joint state, with freshness rules.

Staleness is judged by *receive* time on the node clock (robust to a sensor whose clock is
offset); camera-to-state synchronisation is judged by the messages' own stamps. Cameras arrive
later than joint states (rendering, exposure, transport), so the observation's state is the
one in a short history nearest to the newest image stamp, not simply the latest: the state
the model sees matches its images. An observation is only formed when every source is fresh
and the chosen state is within the tolerance of every image.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from xr1_msgs_py.topics import CAMERA_TABLE

# Observation image keys of the model, in prompt order (the camera table's).
CAMERA_KEYS: tuple[str, ...] = tuple(c.key for c in CAMERA_TABLE)
JOINT_STATE_SOURCE = "joint_states"
STATE_HISTORY = 200  # joint states kept to match camera stamps (2 s at 100 Hz)


@dataclass(frozen=True)
class FreshnessLimits:
    camera_staleness_s: float
    joint_state_staleness_s: float
    camera_state_tolerance_s: float


@dataclass(frozen=True)
class Snapshot:
    """One synchronised observation: what the policy sees and the state chunks refer to."""

    images: dict[str, np.ndarray]  # key -> uint8 (H, W, 3); {} when the worker keeps them
    q: np.ndarray  # joint positions in robot joint order (n,)
    stamp: float  # joint state stamp [s]: the observation's time
    image_stamps: dict[str, float]
    image_received: dict[str, float]  # when each image reached the node [s, node clock]
    frames: dict[str, int] | None = None  # key -> seq of the worker-kept frame (put_frame)


@dataclass
class _Latest:
    value: np.ndarray | None  # None: a frame the worker keeps (seq names it)
    stamp: float
    received: float
    seq: int = 0


class ObservationBuffer:
    """Holds the latest sample of every source; answers freshness and builds observations."""

    def __init__(self, n_joints: int, image_shape: tuple[int, int], limits: FreshnessLimits,
                 camera_keys: tuple[str, ...] = CAMERA_KEYS) -> None:
        self._n = n_joints
        self._shape = (image_shape[0], image_shape[1], 3)
        self._limits = limits
        self._keys = camera_keys
        self._images: dict[str, _Latest] = {}
        self._state: _Latest | None = None
        self._history: deque[_Latest] = deque(maxlen=STATE_HISTORY)
        # Rejected inputs by source: last reason (cleared when a good sample arrives).
        self._rejected: dict[str, str] = {}
        self.rejected_total = 0
        self.rejected_by_code: dict[str, int] = {}  # since start, for /diagnostics

    @property
    def camera_keys(self) -> tuple[str, ...]:
        return self._keys

    def put_image(self, key: str, image: np.ndarray, stamp: float, received: float) -> None:
        """Store a camera frame; raises ValueError naming the problem (the frame is dropped)."""
        if key not in self._keys:
            raise ValueError(f"unknown camera {key!r}; expected one of {self._keys}")
        if image.dtype != np.uint8 or image.shape != self._shape:
            self.reject(key, f"bad_image:{key}")
            raise ValueError(f"camera {key}: expected uint8 {self._shape}, got "
                             f"{image.dtype} {image.shape}")
        self._images[key] = _Latest(image, float(stamp), float(received))
        self._rejected.pop(key, None)

    def put_frame(self, key: str, seq: int, stamp: float, received: float) -> None:
        """A frame the inference worker received and keeps (its camera feed): stamp and
        receive time only, for freshness and sync; the request names it by `seq`."""
        if key not in self._keys:
            raise ValueError(f"unknown camera {key!r}; expected one of {self._keys}")
        self._images[key] = _Latest(None, float(stamp), float(received), int(seq))
        self._rejected.pop(key, None)

    def put_joint_state(self, q: np.ndarray, stamp: float, received: float) -> None:
        """Store joint positions (robot joint order); raises ValueError if not finite / wrong size."""
        q = np.asarray(q, dtype=np.float64)
        if q.shape != (self._n,) or not np.all(np.isfinite(q)):
            self.reject(JOINT_STATE_SOURCE, "bad_joint_state")
            raise ValueError(f"joint state: expected {self._n} finite positions, got shape "
                             f"{q.shape}")
        self._state = _Latest(q, float(stamp), float(received))
        if self._history and stamp < self._history[-1].stamp:
            self._history.clear()  # stamps went back (restarted sim): old states are void
        self._history.append(self._state)
        self._rejected.pop(JOINT_STATE_SOURCE, None)

    def reject(self, source: str, code: str) -> None:
        """Record a malformed input (converted elsewhere) so it shows up in faults."""
        self._rejected[source] = code
        self.rejected_total += 1
        self.rejected_by_code[code] = self.rejected_by_code.get(code, 0) + 1

    def latest_q(self) -> np.ndarray | None:
        return None if self._state is None else self._state.value

    def latest_state(self) -> tuple[np.ndarray, float] | None:
        """The latest joint positions and their stamp [s] (None before the first)."""
        return None if self._state is None else (self._state.value, self._state.stamp)

    def state_received(self) -> float:
        """Receive time of the latest joint state (-inf before the first)."""
        return -math.inf if self._state is None else self._state.received

    def state_fresh(self, now: float) -> bool:
        s = self._state
        return s is not None and 0.0 <= now - s.received <= self._limits.joint_state_staleness_s

    def faults(self, now: float) -> list[str]:
        """Machine-readable fault codes: stale:<source>, bad inputs, out of sync."""
        out = []
        if not self.state_fresh(now):
            out.append(f"stale:{JOINT_STATE_SOURCE}")
        for key in self._keys:
            img = self._images.get(key)
            if img is None or not 0.0 <= now - img.received <= self._limits.camera_staleness_s:
                out.append(f"stale:{key}")
        if not out and self._out_of_sync():
            out.append("camera_state_out_of_sync")
        out.extend(sorted(set(self._rejected.values())))
        return out

    def _matching_state(self) -> _Latest | None:
        """The state nearest in stamp to the newest image, if within tolerance of all images."""
        if not self._keys:
            return self._state
        stamps = [self._images[k].stamp for k in self._keys]
        target = max(stamps)
        best = min(self._history, key=lambda s: abs(s.stamp - target), default=None)
        if best is None:
            return None
        tol = self._limits.camera_state_tolerance_s
        return best if all(abs(t - best.stamp) <= tol for t in stamps) else None

    def _out_of_sync(self) -> bool:
        return self._matching_state() is None

    def snapshot(self, now: float) -> Snapshot | None:
        """The current observation, or None unless every source is fresh and in sync."""
        if not self.state_fresh(now):
            return None
        for key in self._keys:
            img = self._images.get(key)
            if img is None or not 0.0 <= now - img.received <= self._limits.camera_staleness_s:
                return None
        state = self._matching_state()
        if state is None:
            return None
        latest = {k: self._images[k] for k in self._keys}
        kept = any(v.value is None for v in latest.values())
        return Snapshot(images={} if kept else {k: v.value for k, v in latest.items()},
                        q=state.value.copy(), stamp=state.stamp,
                        image_stamps={k: v.stamp for k, v in latest.items()},
                        image_received={k: v.received for k, v in latest.items()},
                        frames={k: v.seq for k, v in latest.items()} if kept else None)

    def clear(self) -> None:
        """Forget everything (e.g. after the clock jumped back: a restarted simulator)."""
        self._images.clear()
        self._state = None
        self._history.clear()
        self._rejected.clear()
