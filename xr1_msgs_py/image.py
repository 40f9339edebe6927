"""sensor_msgs/Image <-> numpy (H, W, C) arrays, without OpenCV and without Python-level copies.

Receiving: `image_to_numpy` returns a zero-copy view of `msg.data` (an ``array.array`` that
rclpy filled with one memcpy), with the row stride taken from `step`; the array shares memory
with the message. Sending: `numpy_to_image` appends the array's bytes to the message's
``array.array`` with one memcpy (``frombytes`` reads the numpy buffer directly), and rclpy's C
converter reads that buffer with one more memcpy at publish time. No per-byte Python loop.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Time
from sensor_msgs.msg import Image

from xr1_msgs_py.errors import MessageError
from xr1_msgs_py.stamps import to_stamp

_T = "sensor_msgs/Image"


@dataclass(frozen=True)
class Encoding:
    """How one `encoding` string lays out a pixel."""

    channels: int
    dtype: str  # numpy type without byte order: "u1", "u2", "f4"

    @property
    def itemsize(self) -> int:
        return np.dtype(self.dtype).itemsize


# The encodings of sensor_msgs/image_encodings.hpp that the stack (and its depth/mono
# peers) may see. Channel order is not reinterpreted: bgr8 arrays are BGR.
ENCODINGS: dict[str, Encoding] = {
    "rgb8": Encoding(3, "u1"),
    "bgr8": Encoding(3, "u1"),
    "rgba8": Encoding(4, "u1"),
    "bgra8": Encoding(4, "u1"),
    "mono8": Encoding(1, "u1"),
    "8UC1": Encoding(1, "u1"),
    "8UC3": Encoding(3, "u1"),
    "mono16": Encoding(1, "u2"),
    "16UC1": Encoding(1, "u2"),
    "32FC1": Encoding(1, "f4"),
}

# Zero-copy channel reorders between encodings of the same layout (a negative-stride view).
_SWAPS = {("bgr8", "rgb8"), ("rgb8", "bgr8"), ("bgra8", "rgba8"), ("rgba8", "bgra8")}


def _encoding(name: str) -> Encoding:
    enc = ENCODINGS.get(name)
    if enc is None:
        raise MessageError(_T, "encoding", f"unsupported encoding {name!r}; known: {sorted(ENCODINGS)}")
    return enc


def image_to_numpy(msg: Image, encoding: str | None = None) -> np.ndarray:
    """View of an Image as an (height, width, channels) array (channels = 1 for mono).

    The result shares memory with `msg.data` (no copy); call ``.copy()`` to keep it beyond
    the message. Multi-byte encodings get a dtype with the message's byte order
    (`is_bigendian`). `encoding` asks for another channel order: rgb8 <-> bgr8 and
    rgba8 <-> bgra8 are served as zero-copy views; anything else raises.
    Raises MessageError naming the field for an unknown encoding, a `step` too small for
    `width`, or `data` whose length is not `step * height`.
    """
    enc = _encoding(msg.encoding)
    height, width, step = msg.height, msg.width, msg.step
    row_bytes = width * enc.channels * enc.itemsize
    if step < row_bytes:
        raise MessageError(
            _T, "step", f"{step} bytes is less than width {width} x {enc.channels} channels x "
            f"{enc.itemsize} bytes = {row_bytes} for {msg.encoding!r}")
    if enc.itemsize > 1 and step % enc.itemsize:
        raise MessageError(_T, "step", f"{step} is not a multiple of the {enc.itemsize}-byte pixel type")
    data = msg.data
    buf = data if isinstance(data, (bytes, bytearray, memoryview)) else memoryview(data)
    nbytes = buf.nbytes if isinstance(buf, memoryview) else len(buf)
    if nbytes != step * height:
        raise MessageError(
            _T, "data", f"has {nbytes} bytes, expected step {step} x height {height} = {step * height}")
    dtype = np.dtype(enc.dtype).newbyteorder(">" if msg.is_bigendian else "<")
    if height == 0 or width == 0:
        return np.zeros((height, width, enc.channels), dtype=dtype)
    # Explicit strides: rows `step` bytes apart, so padding at the end of rows is skipped.
    arr = np.ndarray(
        (height, width, enc.channels), dtype=dtype, buffer=buf,
        strides=(step, enc.channels * enc.itemsize, enc.itemsize))
    if encoding is None or encoding == msg.encoding:
        return arr
    if (msg.encoding, encoding) in _SWAPS:
        return _swap(arr)
    raise MessageError(_T, "encoding", f"cannot view {msg.encoding!r} as {encoding!r}")


def _swap(arr: np.ndarray) -> np.ndarray:
    """RGB <-> BGR (alpha kept last) as a view: reverse the first three channels."""
    if arr.shape[2] == 3:
        return arr[:, :, ::-1]
    # RGBA <-> BGRA: channels 2,1,0,3 cannot be one stride; a copy of 4 channels is needed.
    return arr[:, :, [2, 1, 0, 3]]


def numpy_to_image(
    array: np.ndarray,
    encoding: str = "rgb8",
    stamp: Time | float | None = None,
    frame_id: str = "",
) -> Image:
    """Image message of an (H, W, C) or, for one-channel encodings, (H, W) array.

    The array's dtype must be the encoding's (uint8 for *8, uint16 for mono16/16UC1,
    float32 for 32FC1); multi-byte data keeps the array's byte order (`is_bigendian` set
    to match). The message gets a tight `step` (no row padding). `stamp` is a Time or
    seconds. Raises MessageError naming the argument on a shape / dtype mismatch.
    """
    enc = _encoding(encoding)
    if not isinstance(array, np.ndarray):
        raise MessageError(_T, "data", f"expected a numpy array, got {type(array).__name__}")
    if array.ndim == 2 and enc.channels == 1:
        array = array[:, :, None]
    if array.ndim != 3 or array.shape[2] != enc.channels:
        raise MessageError(
            _T, "data", f"array of shape {array.shape} does not fit {encoding!r} "
            f"(expected (H, W, {enc.channels}))")
    if f"{array.dtype.kind}{array.dtype.itemsize}" != enc.dtype:
        raise MessageError(_T, "data", f"dtype {array.dtype} does not fit {encoding!r} (expected {enc.dtype})")
    height, width = array.shape[0], array.shape[1]
    big = array.dtype.byteorder == ">" or (array.dtype.byteorder == "=" and sys.byteorder == "big")
    msg = Image()
    msg.header.stamp = to_stamp(stamp)
    msg.header.frame_id = frame_id
    msg.height = height
    msg.width = width
    msg.encoding = encoding
    msg.is_bigendian = int(big and enc.itemsize > 1)
    msg.step = width * enc.channels * enc.itemsize
    # One memcpy from the numpy buffer into the message's array.array (copies first only if
    # the array is not C-contiguous, e.g. a crop or a channel-reversed view).
    msg.data.frombytes(np.ascontiguousarray(array).reshape(-1).view(np.uint8))
    return msg
