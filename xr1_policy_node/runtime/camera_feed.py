"""CameraFeed: the camera subscriptions of the inference worker process.

Images are the only large inputs, and the policy is their only reader, so the worker process
subscribes to them itself (its own rclpy context, the topic names the node resolved) and keeps
the last frames of each camera. The control process learns only each frame's identity (a
sequence number), stamp and receive time, through the worker's pipe; a request names the
frames it wants by sequence number. No image is deserialised, copied or locked in the process
that ticks at 100 Hz.

Receive times travel as CLOCK_MONOTONIC readings (one clock for every process of the machine),
so the control process turns them into its own node clock as an age.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

FRAMES_KEPT = 32  # per camera: 2 s at 15 Hz, more than any staleness limit lets a request use


@dataclass(frozen=True)
class FrameInfo:
    """What the control process knows of one frame (the image stays in the worker)."""

    key: str
    seq: int
    stamp: float  # header stamp [s]
    received_mono: float  # time.monotonic() when the worker received it


@dataclass(frozen=True)
class FrameError:
    """A camera message the worker could not use (wrong size or encoding)."""

    key: str
    code: str  # bad_image:<key>
    detail: str


class FrameStore:
    """The last FRAMES_KEPT frames of each camera, by sequence number (thread-safe)."""

    def __init__(self, keys: tuple[str, ...], shape: tuple[int, int, int]) -> None:
        self._shape = shape
        self._frames: dict[str, deque[tuple[int, np.ndarray]]] = {
            k: deque(maxlen=FRAMES_KEPT) for k in keys}
        self._lock = threading.Lock()
        # Sequence numbers unique across worker restarts: a request naming a frame of an
        # earlier worker never gets another image that happens to share its number.
        self._next = time.monotonic_ns()

    def put(self, key: str, image: np.ndarray) -> int:
        """Store a frame (raises ValueError if its shape is not the expected one); its seq."""
        if image.dtype != np.uint8 or image.shape != self._shape:
            raise ValueError(f"camera {key}: expected uint8 {self._shape}, got "
                             f"{image.dtype} {image.shape}")
        with self._lock:
            self._next += 1
            self._frames[key].append((self._next, image))
            return self._next

    def get(self, key: str, seq: int) -> np.ndarray | None:
        with self._lock:
            for s, image in reversed(self._frames.get(key, ())):
                if s == seq:
                    return image
        return None

    def images(self, frames: dict[str, int]) -> dict[str, np.ndarray] | None:
        """The images a request names, or None when one of them has left the store."""
        out = {k: self.get(k, seq) for k, seq in frames.items()}
        return None if any(v is None for v in out.values()) else out


class CameraFeed:
    """Subscribes to the cameras in a context of its own and spins it in a daemon thread."""

    def __init__(self, topics: dict[str, str], store: FrameStore,
                 on_frame: Callable[[FrameInfo], None],
                 on_error: Callable[[FrameError], None], node_name: str = "xr1_camera_feed",
                 namespace: str = "/") -> None:
        """`topics`: camera key -> fully resolved topic name (namespace and remaps applied)."""
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import Image

        from xr1_msgs_py import qos

        self._store, self._on_frame, self._on_error = store, on_frame, on_error
        self._ctx = rclpy.Context()
        rclpy.init(context=self._ctx, args=[])
        self._node = rclpy.create_node(node_name, context=self._ctx, namespace=namespace,
                                       enable_rosout=False, start_parameter_services=False)
        for key, topic in topics.items():
            self._node.create_subscription(Image, topic, lambda m, k=key: self._image(k, m),
                                           qos.SENSOR_QOS)
        self._exe = SingleThreadedExecutor(context=self._ctx)
        self._exe.add_node(self._node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name="xr1-camera-feed", daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            try:
                self._exe.spin_once(timeout_sec=0.05)
            except Exception:  # the context went down under us
                return

    def _image(self, key: str, msg) -> None:
        from xr1_msgs_py.errors import MessageError
        from xr1_msgs_py.image import image_to_numpy
        from xr1_msgs_py.stamps import stamp_to_sec

        received = time.monotonic()
        try:
            seq = self._store.put(key, np.array(image_to_numpy(msg, "rgb8")))
        except (MessageError, ValueError) as e:
            self._on_error(FrameError(key, f"bad_image:{key}", str(e)))
            return
        self._on_frame(FrameInfo(key, seq, stamp_to_sec(msg.header.stamp), received))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._exe.shutdown()
        self._node.destroy_node()
        self._ctx.try_shutdown()
