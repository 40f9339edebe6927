"""Inputs: camera images, the worker's frame receipts, joint states and unconvertible messages
go into the ObservationBuffer; whatever is refused becomes an event in the FaultBook (never a
hold: a bad message is dropped, the last good data stays)."""

from __future__ import annotations

import time

import numpy as np

from xr1_policy_node.runtime.camera_feed import FrameError
from xr1_policy_node.runtime.faults import FaultBook
from xr1_policy_node.runtime.observation import ObservationBuffer


class Inputs:
    def __init__(self, buffer: ObservationBuffer, book: FaultBook, time_base: str) -> None:
        self.buffer, self.book = buffer, book
        self.time_base = time_base  # "receive": frames are stamped when they arrived

    def on_image(self, key: str, image: np.ndarray, stamp: float, now: float) -> None:
        if key in self.buffer.camera_keys:
            try:
                self.buffer.put_image(key, image, stamp, now)
            except ValueError as e:
                self.book.event(f"bad_image:{key}", str(e), now)

    def on_frames(self, events, now: float) -> None:
        """Frames the worker's own camera feed received (FrameInfo) and camera messages it
        could not use (FrameError); receive times become node time by their age."""
        mono = time.monotonic()
        for ev in events:
            if isinstance(ev, FrameError):
                self.on_bad_input(ev.key, ev.code, ev.detail, now)
                continue
            received = now - max(0.0, mono - ev.received_mono)
            stamp = received if self.time_base == "receive" else ev.stamp
            if ev.key in self.buffer.camera_keys:
                self.buffer.put_frame(ev.key, ev.seq, stamp, received)

    def on_joint_state(self, q: np.ndarray, stamp: float, now: float) -> None:
        try:
            self.buffer.put_joint_state(q, stamp, now)
        except ValueError as e:
            self.book.event("bad_joint_state", str(e), now)

    def on_bad_input(self, source: str, code: str, detail: str, now: float) -> None:
        """A message that could not even be converted (wrong encoding, missing joints, ...)."""
        self.buffer.reject(source, code)
        self.book.event(code, detail, now)
