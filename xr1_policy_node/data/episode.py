"""One recording's training samples, and why a recording cannot be used: shared by the reader of
xr1's demonstration bags (data/reader.py) and the reader of any bag through a topic map
(data/mapped_reader.py)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np


class BadRecording(ValueError):  # noqa: N818 - a reason, raised per recording and counted
    """One recording cannot be used; the message is the reason."""


@dataclass
class Episode:
    """The usable samples of one recording (arrays share the sample axis N)."""

    path: Path
    instruction: str
    images: dict[str, np.ndarray]  # cam -> (N, h, w, 3) uint8
    states: np.ndarray  # (N, S) float32
    actions: np.ndarray  # (N, H, D) float32
    action_mask: np.ndarray  # (D,) bool, False where the layout masks a dimension
    stamps: np.ndarray  # (N,) s
    reference_q: np.ndarray  # (N, n) joint positions (joint_order)
    # (N, H, D) the chunk the robot was executing at each sample's frame, relative to its state
    # (data/committed.py); NaN rows where none was (None: not known)
    committed: np.ndarray | None = None
    unmatched: int = 0  # chunks dropped for lack of a camera frame near their stamp
    step_dt: float = 0.0  # [s] between a chunk's actions, as recorded (0: not known)
    # (N, 3) the measured base twist (vx, vy, wz, base frame) at each sample; None: not recorded
    base_twist: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.states.shape[0])


def check_gaps(name: str, stamps: np.ndarray, max_gap: float) -> None:
    if stamps.size >= 2:
        gaps = np.diff(np.sort(stamps))
        if gaps.max() > max_gap:
            i = int(np.argmax(gaps))
            raise BadRecording(f"gap: {gaps[i]:.2f} s without {name} at t={np.sort(stamps)[i]:.2f} s "
                               f"(max {max_gap} s)")
