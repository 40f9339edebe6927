"""Instruction validation: size cap and strict UTF-8, from raw CDR bytes.

The node subscribes to /instruction with ``raw=True`` so that a message with invalid UTF-8
cannot raise inside rclpy's deserializer; the string is decoded here, where the error can be
reported as a fault instead of killing the callback.
"""

from __future__ import annotations

import struct


class InstructionError(ValueError):
    """An instruction that is not accepted; the message names why."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code


def cdr_string_payload(raw: bytes) -> bytes:
    """The bytes of a serialized std_msgs/String (CDR: 4-byte encapsulation, uint32 length)."""
    if len(raw) < 8:
        raise InstructionError("instruction_malformed", f"serialized String of {len(raw)} bytes")
    little = raw[1] == 1  # encapsulation id 0x0001 = CDR_LE, 0x0000 = CDR_BE
    (length,) = struct.unpack("<I" if little else ">I", raw[4:8])
    if length == 0 or 8 + length > len(raw):
        raise InstructionError("instruction_malformed",
                               f"String length field {length} does not fit {len(raw)} bytes")
    return raw[8:8 + length - 1]  # length counts the terminating NUL


def validate_instruction(payload: bytes, max_bytes: int) -> str:
    """Decode and check an instruction; '' means pause. Raises InstructionError."""
    if len(payload) > max_bytes:
        raise InstructionError("instruction_too_long",
                               f"instruction of {len(payload)} bytes exceeds {max_bytes}")
    try:
        text = payload.decode("utf-8")
    except UnicodeDecodeError as e:
        raise InstructionError("instruction_bad_utf8",
                               f"instruction is not valid UTF-8 ({e.reason} at byte {e.start})"
                               ) from None
    if "\x00" in text:
        raise InstructionError("instruction_malformed", "instruction contains a NUL character")
    return text.strip()
