"""Inspect and recover recordings, truncated ones included, without crashing.

`inspect()` walks an MCAP file record by record and reports how far it is readable: complete
records, chunks whose CRC checks, messages per topic, and where and why it stopped (a torn
chunk, a missing footer). `iter_messages()` yields the readable messages. `recover()` rewrites
the readable part of a damaged recording into a new, complete rosbag2 directory (like
`mcap recover`), which every reader accepts.
"""

from __future__ import annotations

import io
import struct
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Footer, Header, Message, Schema
from mcap.stream_reader import breakup_chunk

from .writer import MAGIC, BagWriter

_OPCODE_NAMES = {int(op): op.name for op in Opcode}


@dataclass
class InspectReport:
    path: Path
    file_size: int = 0
    profile: str = ""
    library: str = ""
    readable_bytes: int = 0  # offset after the last record that could be read
    chunks: int = 0  # chunks read (CRC checked)
    messages: Counter = field(default_factory=Counter)  # topic -> readable messages
    types: dict[str, str] = field(default_factory=dict)  # topic -> pkg/msg/Type
    first_ns: int | None = None
    last_ns: int | None = None
    footer: bool = False  # the file ends in a footer + magic (complete or checkpointed)
    summary: bool = False  # the footer points at a summary section (closed cleanly)
    error: str = ""  # why reading stopped early; "" when the whole file was read

    @property
    def message_count(self) -> int:
        return sum(self.messages.values())

    @property
    def ok(self) -> bool:
        return not self.error

    def describe(self) -> str:
        state = ("complete" if self.summary else "readable (no summary: recorder did not close)"
                 if self.footer else "TRUNCATED")
        lines = [f"{self.path}: {state}",
                 f"  readable: {self.readable_bytes} of {self.file_size} bytes, {self.chunks} "
                 f"chunks, {self.message_count} messages"]
        if self.first_ns is not None and self.last_ns is not None:
            lines.append(f"  time: {self.first_ns / 1e9:.3f} .. {self.last_ns / 1e9:.3f} s "
                         f"({(self.last_ns - self.first_ns) / 1e9:.3f} s)")
        for topic in sorted(self.types):
            lines.append(f"  {topic:48s} {self.types[topic]:36s} {self.messages[topic]:8d}")
        if self.error:
            lines.append(f"  stopped: {self.error}")
        return "\n".join(lines)


def mcap_file(path: str | Path) -> Path:
    """The .mcap file of a rosbag2 directory (or the path itself when it is a file)."""
    path = Path(path)
    if path.is_dir():
        files = sorted(path.glob("*.mcap"))
        if not files:
            raise FileNotFoundError(f"no .mcap file in {path}")
        if len(files) > 1:
            raise ValueError(f"{path} holds {len(files)} .mcap files; name one")
        return files[0]
    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist")
    return path


class _Walk:
    """One pass over the records; yields (topic, type, message) and fills the report."""

    def __init__(self, path: Path, report: InspectReport) -> None:
        self.path = path
        self.report = report
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}

    def _on_record(self, record: object) -> Iterator[tuple[Channel, Schema | None, Message]]:
        if isinstance(record, Schema):
            self.schemas[record.id] = record
        elif isinstance(record, Channel):
            self.channels[record.id] = record
            schema = self.schemas.get(record.schema_id)
            self.report.types[record.topic] = schema.name if schema else ""
            self.report.messages.setdefault(record.topic, 0)
        elif isinstance(record, Message):
            channel = self.channels.get(record.channel_id)
            if channel is None:
                raise ValueError(f"message on unknown channel {record.channel_id}")
            self.report.messages[channel.topic] += 1
            t = record.log_time
            r = self.report
            r.first_ns = t if r.first_ns is None else min(r.first_ns, t)
            r.last_ns = t if r.last_ns is None else max(r.last_ns, t)
            yield channel, self.schemas.get(channel.schema_id), record

    def run(self) -> Iterator[tuple[Channel, Schema | None, Message]]:
        r = self.report
        with open(self.path, "rb") as f:
            f.seek(0, io.SEEK_END)
            r.file_size = f.tell()
            f.seek(0)
            if f.read(8) != MAGIC:
                r.error = "not an MCAP file (bad magic at byte 0)"
                return
            pos = r.readable_bytes = 8
            in_summary = False  # after DataEnd come indexes and repeated schemas/channels
            while True:
                head = f.read(9)
                if len(head) < 9:
                    r.error = (f"file ends at byte {pos} without a footer (truncated: the "
                               "recorder was killed or the disk filled)")
                    return
                opcode, length = struct.unpack("<BQ", head)
                name = _OPCODE_NAMES.get(opcode, f"opcode 0x{opcode:02x}")
                if pos + 9 + length > r.file_size:
                    r.error = (f"truncated {name} record at byte {pos}: needs {length} bytes, "
                               f"{r.file_size - pos - 9} present")
                    return
                body = f.read(length)
                stream = ReadDataStream(io.BytesIO(body))
                try:
                    if opcode == Opcode.FOOTER:
                        footer = Footer.read(stream)
                        r.footer = f.read(8) == MAGIC
                        r.summary = r.footer and footer.summary_start != 0
                        if not r.footer:
                            r.error = f"footer at byte {pos} is not followed by the end magic"
                        return
                    if opcode == Opcode.HEADER:
                        header = Header.read(stream)
                        r.profile, r.library = header.profile, header.library
                    elif opcode == Opcode.DATA_END:
                        r.readable_bytes = pos + 9 + length
                        in_summary = True
                    elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL) and not in_summary:
                        cls = Schema if opcode == Opcode.SCHEMA else Channel
                        yield from self._on_record(cls.read(stream))
                    elif opcode == Opcode.MESSAGE:
                        yield from self._on_record(Message.read(stream, length))
                    elif opcode == Opcode.CHUNK:
                        records = breakup_chunk(Chunk.read(stream), validate_crc=True)
                        for record in records:
                            yield from self._on_record(record)
                        r.chunks += 1
                except Exception as exc:  # a damaged record: report it and stop, never crash
                    r.error = f"damaged {name} record at byte {pos}: {type(exc).__name__}: {exc}"
                    return
                pos += 9 + length
                if not in_summary:
                    r.readable_bytes = pos


def inspect(path: str | Path) -> InspectReport:
    """How far the recording at `path` (directory or .mcap file) can be read."""
    file = mcap_file(path)
    report = InspectReport(path=file)
    for _ in _Walk(file, report).run():
        pass
    return report


def iter_messages(path: str | Path) -> Iterator[tuple[str, str, int, bytes]]:
    """(topic, type, log_time_ns, cdr bytes) of every readable message, in file order."""
    file = mcap_file(path)
    report = InspectReport(path=file)
    for channel, schema, message in _Walk(file, report).run():
        yield channel.topic, schema.name if schema else "", message.log_time, message.data


def recover(path: str | Path, out_dir: str | Path, compression: str = "zstd") -> InspectReport:
    """Copy the readable messages of `path` into a new, complete rosbag2 directory."""
    file = mcap_file(path)
    report = InspectReport(path=file)
    writer = BagWriter(out_dir, compression=compression,
                       custom_data={"xr1_recovered_from": str(file)})
    try:
        for channel, schema, message in _Walk(file, report).run():
            if schema is None:
                continue
            if channel.topic not in writer.topics:
                writer.add_topic(channel.topic, schema.name, schema_text=schema.data.decode(),
                                 type_hash=channel.metadata.get("topic_type_hash", ""))
            writer.write(channel.topic, message.data, message.log_time, message.publish_time)
        writer.custom_data["xr1_recovery_stopped"] = report.error
    finally:
        writer.close()
    return report
