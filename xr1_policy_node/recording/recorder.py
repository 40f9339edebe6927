"""EpisodeRecorder: record ROS messages into a rosbag2 MCAP directory off the control path.

`write()` only puts a reference on a bounded queue and returns at once (False when the message
was dropped); a writer thread serialises, chunks and writes. A full queue drops the newest
message and counts it; a failing disk (unwritable, full) stops the recording with a clear
`RecordingError` in `.error` and every later message is counted as dropped: the caller keeps
controlling and never sees an exception from `write()`.

Messages handed to `write()` must not be mutated afterwards (the thread serialises them later).
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from xr1_msgs_py.bag.schema import SchemaError, type_name_of
from xr1_msgs_py.bag.writer import DEFAULT_CHUNK_SIZE, BagWriter, RecordingError

_log = logging.getLogger(__name__)
_STOP = object()


@dataclass(frozen=True)
class RecorderStats:
    enqueued: int
    written: int  # handed to the bag (flushed or in the open chunk)
    flushed: int  # on disk, readable after a crash
    dropped_queue_full: int
    dropped_after_error: int
    dropped_bad_message: int
    queue_depth: int
    error: str  # "" while healthy


class EpisodeRecorder:
    """Record one episode into `directory` (a rosbag2 directory that must not exist yet)."""

    def __init__(self, directory: str | Path, *, queue_size: int = 512,
                 flush_interval_s: float = 1.0, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 compression: str = "zstd", fsync: bool = False,
                 custom_data: dict[str, str] | None = None,
                 logger: logging.Logger | None = None) -> None:
        """flush_interval_s: the open chunk is written at least this often (s), bounding what
        a crash can lose; chunk_size: bytes per chunk (written earlier when full).
        Raises RecordingError when the directory cannot be created or written."""
        if queue_size <= 0 or flush_interval_s <= 0:
            raise ValueError("queue_size and flush_interval_s must be positive")
        self._log = logger or _log
        self._bag = BagWriter(directory, chunk_size=chunk_size, compression=compression,
                              fsync=fsync, custom_data=custom_data)
        self.path = self._bag.path
        self.flush_interval_s = flush_interval_s
        self._queue: queue.Queue = queue.Queue(maxsize=queue_size)
        self._counts: Counter[str] = Counter()
        self._lock = threading.Lock()
        self._error: RecordingError | None = None
        self._bad_topics: dict[str, str] = {}
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="xr1-recorder", daemon=True)
        self._thread.start()

    # --- producer side (any thread, never blocks) ------------------------------------------
    def write(self, topic: str, msg: object, stamp_ns: int) -> bool:
        """Queue an rclpy message logged at `stamp_ns` (ns). False when it is dropped."""
        return self._put((topic, None, msg, int(stamp_ns), None))

    def write_serialized(self, topic: str, msg_type: str, data: bytes, stamp_ns: int,
                         publish_time_ns: int | None = None) -> bool:
        """Queue a CDR-serialised message of type `msg_type` (pkg/msg/Type)."""
        return self._put((topic, msg_type, bytes(data), int(stamp_ns), publish_time_ns))

    def add_topic(self, topic: str, msg_type: str, qos: list[dict] | None = None) -> bool:
        """Declare a topic before its first message (so an empty topic still shows up)."""
        return self._put(("__add__", topic, msg_type, qos, None))

    def _put(self, item: tuple) -> bool:
        if self._error is not None or self._closed:
            self._count("dropped_after_error")
            return False
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self._count("dropped_queue_full")
            return False
        self._count("enqueued")
        return True

    @property
    def error(self) -> RecordingError | None:
        return self._error

    @property
    def healthy(self) -> bool:
        return self._error is None and not self._closed

    def stats(self) -> RecorderStats:
        with self._lock:
            c = dict(self._counts)
        return RecorderStats(
            enqueued=c.get("enqueued", 0), written=c.get("written", 0),
            flushed=c.get("flushed", 0), dropped_queue_full=c.get("dropped_queue_full", 0),
            dropped_after_error=c.get("dropped_after_error", 0),
            dropped_bad_message=c.get("dropped_bad_message", 0),
            queue_depth=self._queue.qsize(), error=str(self._error or ""))

    def close(self, timeout_s: float = 10.0) -> RecorderStats:
        """Write what is queued, finish the file (summary, metadata.yaml), stop the thread."""
        if not self._closed:
            self._closed = True
            while self._thread.is_alive():
                try:
                    self._queue.put(_STOP, timeout=0.1)
                    break
                except queue.Full:
                    continue
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                self._log.error("recorder thread did not finish within %.1f s", timeout_s)
        return self.stats()

    def __enter__(self) -> EpisodeRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- writer thread ---------------------------------------------------------------------
    def _count(self, key: str, n: int = 1) -> None:
        with self._lock:
            self._counts[key] += n

    def _run(self) -> None:
        last_flush = time.monotonic()
        while True:
            timeout = max(0.0, self.flush_interval_s - (time.monotonic() - last_flush))
            try:
                item = self._queue.get(timeout=timeout)
            except queue.Empty:
                item = None
            if item is _STOP:
                break
            if self._error is None:
                try:
                    if item is not None:
                        self._handle(item)
                    if time.monotonic() - last_flush >= self.flush_interval_s:
                        self._flush()
                        last_flush = time.monotonic()
                except RecordingError as exc:
                    self._fail(exc)
            elif item is not None:
                self._count("dropped_after_error")
        self._finish()

    def _handle(self, item: tuple) -> None:
        head = item[0]
        if head == "__add__":
            _, topic, msg_type, qos, _ = item
            self._ensure_topic(topic, msg_type, qos)
            return
        topic, msg_type, payload, stamp_ns, publish_ns = item
        try:
            if msg_type is None:
                from rclpy.serialization import serialize_message  # lazy: library stays ROS-free

                msg_type = type_name_of(payload)
                payload = serialize_message(payload)
            if not self._ensure_topic(topic, msg_type, None):
                self._count("dropped_bad_message")
                return
            self._bag.write(topic, payload, stamp_ns, publish_ns)
        except (SchemaError, TypeError, ValueError) as exc:
            self._bad(topic, f"cannot record a message on {topic}: {exc}")
            self._count("dropped_bad_message")
            return
        self._count("written")
        if self._bag.pending_bytes == 0:  # the write completed a chunk
            self._sync_flushed()

    def _ensure_topic(self, topic: str, msg_type: str, qos: list[dict] | None) -> bool:
        if topic in self._bad_topics:
            return False
        known = self._bag.topics.get(topic)
        if known is not None:
            if known.msg_type != msg_type:
                self._bad(topic, f"{topic} changed type from {known.msg_type} to {msg_type}")
                return False
            return True
        try:
            self._bag.add_topic(topic, msg_type, qos)
        except (SchemaError, ValueError) as exc:
            self._bad(topic, f"cannot record {topic} ({msg_type}): {exc}")
            return False
        return True

    def _bad(self, topic: str, reason: str) -> None:
        if topic not in self._bad_topics:
            self._bad_topics[topic] = reason
            self._log.error("%s; messages on it are dropped", reason)

    def _flush(self) -> None:
        self._bag.flush()
        self._sync_flushed()

    def _sync_flushed(self) -> None:
        with self._lock:
            self._counts["flushed"] = self._bag.flushed_messages

    def _fail(self, exc: RecordingError) -> None:
        self._error = exc
        self._log.error("recording to %s stopped: %s (control continues)", self.path, exc)
        self._bag.abort()

    def _finish(self) -> None:
        if self._error is None:
            try:
                self._bag.close()
                self._sync_flushed()
            except RecordingError as exc:
                self._fail(exc)
        while True:  # anything left after a failure counts as dropped
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                break
            if item is not _STOP:
                self._count("dropped_after_error")
