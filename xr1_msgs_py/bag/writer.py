"""A rosbag2 (MCAP storage) directory writer that stays readable when the process dies.

Layout: `<dir>/metadata.yaml` + `<dir>/<dir name>_0.mcap`, profile `ros2`, CDR messages, schemas
in the `ros2msg` encoding (what `ros2 bag record` writes in Jazzy, metadata version 9).

Crash safety: messages collect in an in-memory chunk; when it reaches `chunk_size` bytes (or the
owner calls `flush()`, e.g. once a second) the chunk, its message indexes and a *checkpoint
tail* (DataEnd + Footer without summary + magic) go to the file in one `pwrite` at the end of
the data section; the next write overwrites that tail. Between writes the file is therefore a
complete, index-less MCAP file and `metadata.yaml` (rewritten atomically after each flush)
counts exactly the flushed messages: rosbags, Foxglove, the mcap readers and `ros2 bag info`
read a killed recording as is, up to the last flushed chunk. Only a kill in the middle of a
`pwrite` leaves a torn tail; `reader.recover()` rewrites such a file. `close()` adds the
summary (schemas, channels, statistics, chunk indexes, rosbag2 metadata) like rosbag2 does.
"""

from __future__ import annotations

import errno
import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

from .cdr import trim_cdr
from .schema import MessageSchema, message_schema, normalise_type

MAGIC = b"\x89MCAP0\r\n"
LIBRARY = "xr1-recorder/0.1 (rosbag2-compatible MCAP)"
METADATA_VERSION = 9  # rosbag2 in Jazzy
DEFAULT_CHUNK_SIZE = 1 << 20  # bytes of uncompressed messages per chunk
INFINITE = {"sec": 9223372036, "nsec": 854775807}  # rmw's "infinite" duration, as rosbag2 dumps it


class RecordingError(OSError):
    """The recording cannot be written (directory, permissions, disk space); says which file."""


def qos_profile(reliability: str = "reliable", durability: str = "volatile",
                history: str = "keep_last", depth: int = 10) -> dict:
    """One offered QoS profile in the metadata v9 form (string enums)."""
    return {
        "history": history,
        "depth": depth,
        "reliability": reliability,
        "durability": durability,
        "deadline": dict(INFINITE),
        "lifespan": dict(INFINITE),
        "liveliness": "automatic",
        "liveliness_lease_duration": dict(INFINITE),
        "avoid_ros_namespace_conventions": False,
    }


@dataclass
class TopicInfo:
    topic: str
    msg_type: str
    channel_id: int
    type_hash: str
    qos: list[dict]
    trim: bool = True  # False when the definition is not known locally (recovered schemas)
    flushed_count: int = 0  # messages that are on disk (in a written chunk)
    pending_count: int = 0  # messages in the open chunk


@dataclass
class _OpenChunk:
    builder: RecordBuilder = field(default_factory=RecordBuilder)
    index: dict[int, list[tuple[int, int]]] = field(default_factory=dict)
    start: int = 0
    end: int = 0
    count: int = 0


def _records(*records) -> bytes:
    builder = RecordBuilder()
    for record in records:
        record.write(builder)
    return builder.end()


def _checkpoint_tail() -> bytes:
    return _records(DataEnd(0), Footer(summary_start=0, summary_offset_start=0, summary_crc=0)) + MAGIC


def _compressor(name: str):
    if name in ("", "none"):
        return "", lambda data: data
    if name == "zstd":
        import zstandard

        c = zstandard.ZstdCompressor(level=1)  # fast: the recorder shares the robot's CPU
        return "zstd", c.compress
    if name == "lz4":
        import lz4.frame

        return "lz4", lz4.frame.compress
    raise ValueError(f"unknown chunk compression {name!r}; use 'none', 'zstd' or 'lz4'")


class BagWriter:
    """Write one rosbag2 directory; not thread-safe (the recorder's writer thread owns it)."""

    def __init__(self, path: str | os.PathLike, *, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 compression: str = "zstd", fsync: bool = False,
                 custom_data: dict[str, str] | None = None) -> None:
        """path: bag directory to create (must not exist, or be empty); chunk_size in bytes;
        fsync: also fsync after each flush (survives power loss, costs a disk round trip)."""
        if chunk_size <= 0:
            raise ValueError(f"chunk_size must be positive, got {chunk_size}")
        self.path = Path(path)
        self.chunk_size = chunk_size
        self.compression, self._compress = _compressor(compression)
        self.fsync = fsync
        self.custom_data = dict(custom_data or {})
        self.file_path = self.path / f"{self.path.name}_0.mcap"
        self._make_dir()
        try:
            self._fd = os.open(self.file_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except OSError as exc:
            raise RecordingError(exc.errno, f"cannot create {self.file_path}: {exc.strerror}") from exc
        self._tail = _checkpoint_tail()
        self.topics: dict[str, TopicInfo] = {}
        self._schemas: dict[str, Schema] = {}
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._chunk = _OpenChunk()
        self._start_ns: int | None = None  # over flushed messages
        self._end_ns = 0
        self._closed = False
        self._data_end = 0
        self._append(MAGIC + _records(Header(profile="ros2", library=LIBRARY)))
        self._write_metadata(complete=False)

    # --- public API ------------------------------------------------------------------------
    def add_topic(self, topic: str, msg_type: str, qos: list[dict] | None = None, *,
                  schema_text: str | None = None, type_hash: str = "") -> TopicInfo:
        """Register a topic (and its type's schema, once). Returns the existing one if known.
        schema_text: the ros2msg definition when not taken from the installed .msg files."""
        if topic in self.topics:
            known = self.topics[topic]
            if known.msg_type != msg_type:
                raise ValueError(f"topic {topic} is recorded as {known.msg_type}, not {msg_type}")
            return known
        schema_def = (message_schema(msg_type) if schema_text is None
                      else MessageSchema(normalise_type(msg_type), schema_text, type_hash))
        records = []
        if schema_def.name not in self._schemas:
            schema = Schema(id=len(self._schemas) + 1, name=schema_def.name, encoding="ros2msg",
                            data=schema_def.text.encode())
            self._schemas[schema_def.name] = schema
            records.append(schema)
        qos = list(qos) if qos else [qos_profile()]
        channel = Channel(
            id=len(self._channels) + 1, topic=topic, message_encoding="cdr",
            schema_id=self._schemas[schema_def.name].id,
            metadata={"offered_qos_profiles": yaml.safe_dump(qos, sort_keys=False).strip(),
                      "topic_type_hash": schema_def.type_hash},
        )
        records.append(channel)
        self._channels.append(channel)
        info = TopicInfo(topic, schema_def.name, channel.id, schema_def.type_hash, qos,
                         trim=schema_text is None)
        self.topics[topic] = info
        # Channel records go straight to the data section so a crash keeps them.
        self._append(_records(*records))
        self._write_metadata(complete=False)
        return info

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Add one CDR-serialised message; writes a chunk when the open one is full.
        Trailing bytes past the message (rclpy's serialize_message pads some) are cut off."""
        info = self.topics.get(topic)
        if info is None:
            raise KeyError(f"topic {topic} was not added to {self.path}")
        data = trim_cdr(info.msg_type, data) if info.trim else data
        if log_time_ns < 0:
            raise ValueError(f"negative timestamp {log_time_ns} on {topic}")
        chunk = self._chunk
        offset = chunk.builder.count
        Message(channel_id=info.channel_id, sequence=0, log_time=log_time_ns,
                publish_time=log_time_ns if publish_time_ns is None else publish_time_ns,
                data=bytes(data)).write(chunk.builder)
        chunk.index.setdefault(info.channel_id, []).append((log_time_ns, offset))
        chunk.start = log_time_ns if chunk.count == 0 else min(chunk.start, log_time_ns)
        chunk.end = max(chunk.end, log_time_ns)
        chunk.count += 1
        info.pending_count += 1
        if chunk.builder.count >= self.chunk_size:
            self.flush()

    def flush(self) -> None:
        """Write the open chunk (if any) and the checkpoint tail, then metadata.yaml."""
        if self._chunk.count == 0:
            return
        chunk, self._chunk = self._chunk, _OpenChunk()
        raw = chunk.builder.end()
        packed = self._compress(raw)
        chunk_start = self._data_end
        chunk_bytes = _records(Chunk(compression=self.compression, data=packed,
                                     message_start_time=chunk.start, message_end_time=chunk.end,
                                     uncompressed_crc=zlib.crc32(raw), uncompressed_size=len(raw)))
        index_offsets: dict[int, int] = {}
        index_builder = RecordBuilder()
        for channel_id, entries in chunk.index.items():
            index_offsets[channel_id] = chunk_start + len(chunk_bytes) + index_builder.count
            MessageIndex(channel_id=channel_id, records=entries).write(index_builder)
        index_bytes = index_builder.end()
        self._append(chunk_bytes + index_bytes)
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=chunk.start, message_end_time=chunk.end,
            chunk_start_offset=chunk_start, chunk_length=len(chunk_bytes),
            message_index_offsets=index_offsets, message_index_length=len(index_bytes),
            compression=self.compression, compressed_size=len(packed),
            uncompressed_size=len(raw)))
        for info in self.topics.values():
            info.flushed_count += info.pending_count
            info.pending_count = 0
        self._start_ns = chunk.start if self._start_ns is None else min(self._start_ns, chunk.start)
        self._end_ns = max(self._end_ns, chunk.end)
        self._write_metadata(complete=False)

    @property
    def pending_bytes(self) -> int:
        return self._chunk.builder.count

    @property
    def flushed_messages(self) -> int:
        return sum(t.flushed_count for t in self.topics.values())

    def close(self) -> None:
        """Flush, write the summary section and the final metadata.yaml. Idempotent."""
        if self._closed:
            return
        self.flush()
        summary = self._summary_bytes()
        self._pwrite(summary, self._data_end)
        if self.fsync:
            os.fsync(self._fd)
        os.close(self._fd)
        self._closed = True
        self._write_metadata(complete=True)

    def abort(self) -> None:
        """Close the file without the summary (what is flushed stays readable)."""
        if not self._closed:
            self._closed = True
            os.close(self._fd)

    # --- internals -------------------------------------------------------------------------
    def _make_dir(self) -> None:
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise RecordingError(exc.errno, f"cannot create recording directory {self.path}: "
                                 f"{exc.strerror}") from exc
        if any(self.path.iterdir()):
            raise RecordingError(errno.EEXIST, f"recording directory {self.path} is not empty; "
                                 "refusing to overwrite a recording")
        if not os.access(self.path, os.W_OK):
            raise RecordingError(errno.EACCES, f"recording directory {self.path} is not writable")

    def _pwrite(self, data: bytes, offset: int) -> None:
        view = memoryview(data)
        written = 0
        try:
            while written < len(view):
                written += os.pwrite(self._fd, view[written:], offset + written)
        except OSError as exc:
            what = "disk full" if exc.errno in (errno.ENOSPC, errno.EDQUOT) else exc.strerror
            raise RecordingError(exc.errno, f"writing {self.file_path} failed after "
                                 f"{offset + written} bytes: {what}") from exc

    def _append(self, data: bytes) -> None:
        """Data records + checkpoint tail in one write; the tail is overwritten next time."""
        self._pwrite(data + self._tail, self._data_end)
        self._data_end += len(data)
        if self.fsync:
            os.fsync(self._fd)

    def _summary_bytes(self) -> bytes:
        start = self._data_end
        meta_record = Metadata(name="rosbag2", metadata={
            "serialized_metadata": yaml.safe_dump(self._metadata(True)["rosbag2_bagfile_information"],
                                                  sort_keys=False)})
        meta_bytes = _records(meta_record)
        data_tail = meta_bytes + _records(DataEnd(0))
        summary_start = start + len(data_tail)
        builder = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: int, records: list) -> None:
            begin = builder.count
            for record in records:
                record.write(builder)
            if records:
                offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + begin,
                                             group_length=builder.count - begin))

        counts = {t.channel_id: t.flushed_count for t in self.topics.values()}
        stats = Statistics(
            message_count=sum(counts.values()), schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=0, metadata_count=1,
            chunk_count=len(self._chunk_indexes), message_start_time=self._start_ns or 0,
            message_end_time=self._end_ns, channel_message_counts=counts)
        group(Opcode.SCHEMA, list(self._schemas.values()))
        group(Opcode.CHANNEL, self._channels)
        group(Opcode.STATISTICS, [stats])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.METADATA_INDEX, [MetadataIndex(offset=start, length=len(meta_bytes),
                                                    name="rosbag2")])
        offset_start = summary_start + builder.count
        for offset in offsets:
            offset.write(builder)
        summary = builder.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, offset_start), crc)
        footer = _records(Footer(summary_start=summary_start, summary_offset_start=offset_start,
                                 summary_crc=crc))
        return data_tail + summary + footer + MAGIC

    def _metadata(self, complete: bool) -> dict:
        count = self.flushed_messages
        start = self._start_ns or 0
        duration = max(0, self._end_ns - start) if count else 0
        custom = dict(self.custom_data)
        custom["xr1_recorder_closed_cleanly"] = "true" if complete else "false"
        return {"rosbag2_bagfile_information": {
            "version": METADATA_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {"topic_metadata": {"name": t.topic, "type": t.msg_type,
                                    "serialization_format": "cdr",
                                    "offered_qos_profiles": t.qos,
                                    "type_description_hash": t.type_hash},
                 "message_count": t.flushed_count}
                for t in self.topics.values()],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.file_path.name],
            "files": [{"path": self.file_path.name,
                       "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration}, "message_count": count}],
            "custom_data": custom,
            "ros_distro": "jazzy",
        }}

    def _write_metadata(self, complete: bool) -> None:
        target = self.path / "metadata.yaml"
        tmp = self.path / ".metadata.yaml.tmp"
        try:
            tmp.write_text(yaml.safe_dump(self._metadata(complete), sort_keys=False))
            os.replace(tmp, target)  # atomic: a reader sees the old or the new file, never half
        except OSError as exc:
            what = "disk full" if exc.errno in (errno.ENOSPC, errno.EDQUOT) else exc.strerror
            raise RecordingError(exc.errno, f"writing {target} failed: {what}") from exc
