"""Exact length of a CDR (XCDR1) message, from its .msg definition.

Why: `rclpy.serialization.serialize_message` of the Jazzy wheels returns a buffer longer than
the message when a float64 sequence is empty (it reports Fast CDR's size *estimate*; the extra
bytes are uninitialised memory). What a subscription receives from the wire is exact. Strict
readers (rosbags) reject the padded form, so the recorder trims to the length computed here.
"""

from __future__ import annotations

import struct
from functools import cache

from .schema import Field, SchemaError, message_text, parse_fields

_PRIMITIVE_SIZE = {
    "bool": 1, "byte": 1, "char": 1, "int8": 1, "uint8": 1, "int16": 2, "uint16": 2,
    "int32": 4, "uint32": 4, "float32": 4, "int64": 8, "uint64": 8, "float64": 8,
}
_HEADER = 4  # encapsulation: alignment counts from the byte after it


@cache
def _fields(msg_type: str) -> tuple[Field, ...]:
    return tuple(parse_fields(msg_type, message_text(msg_type)))


class _Walker:
    def __init__(self, data: bytes | memoryview) -> None:
        self.data = memoryview(data)
        self.pos = _HEADER
        if len(self.data) < _HEADER:
            raise SchemaError("CDR data shorter than its encapsulation header")
        self.little = self.data[1] == 1  # CDR_LE = 0x0001, CDR_BE = 0x0000

    def align(self, n: int) -> None:
        self.pos += (-(self.pos - _HEADER)) % n

    def u32(self) -> int:
        self.align(4)
        if self.pos + 4 > len(self.data):
            raise SchemaError("CDR data ends inside a length field")
        (value,) = struct.unpack_from("<I" if self.little else ">I", self.data, self.pos)
        self.pos += 4
        return value

    def skip(self, n: int) -> None:
        self.pos += n
        if self.pos > len(self.data):
            raise SchemaError("CDR data ends inside a field")

    def string(self, wide: bool) -> None:
        length = self.u32()
        self.skip(length * (4 if wide else 1))

    def value(self, base: str) -> None:
        if base in ("string", "wstring"):
            self.string(base == "wstring")
        elif base in _PRIMITIVE_SIZE:
            size = _PRIMITIVE_SIZE[base]
            self.align(size)
            self.skip(size)
        else:
            self.message(base)

    def values(self, base: str, count: int) -> None:
        if count == 0:
            return  # Fast DDS writes no alignment padding for an empty array
        if base in _PRIMITIVE_SIZE:
            size = _PRIMITIVE_SIZE[base]
            self.align(size)
            self.skip(size * count)
        else:
            for _ in range(count):
                self.value(base)

    def message(self, msg_type: str) -> None:
        fields = _fields(msg_type)
        if not fields:
            self.skip(1)  # an empty message is serialised as one uint8 (structure_needs_at_least_one_member)
            return
        for f in fields:
            if f.array == "":
                self.value(f.base)
            elif f.array == "fixed":
                self.values(f.base, f.size)
            else:
                self.values(f.base, self.u32())


def cdr_length(msg_type: str, data: bytes | memoryview) -> int:
    """Bytes of `data` (encapsulation header included) that the message occupies."""
    walker = _Walker(data)
    walker.message(msg_type)
    return walker.pos


def trim_cdr(msg_type: str, data: bytes) -> bytes:
    """`data` without trailing bytes past the message; raises SchemaError if it is too short."""
    length = cdr_length(msg_type, data)
    return data if length >= len(data) else data[:length]
