"""Instruction validation from raw CDR bytes: size cap, strict UTF-8, pause on empty."""

import struct

import pytest
from rclpy.serialization import serialize_message
from std_msgs.msg import String

from xr1_policy_node.runtime.instruction import (
    InstructionError,
    cdr_string_payload,
    validate_instruction,
)


def test_payload_matches_rclpy_serialization():
    raw = serialize_message(String(data="pick up the red cube ü"))
    assert cdr_string_payload(raw).decode() == "pick up the red cube ü"
    assert validate_instruction(cdr_string_payload(raw), 100) == "pick up the red cube ü"


def test_empty_means_pause():
    assert validate_instruction(cdr_string_payload(serialize_message(String(data=""))), 10) == ""


def test_too_long_rejected_not_truncated():
    with pytest.raises(InstructionError, match="100000 bytes exceeds 1024") as e:
        validate_instruction(b"a" * 100_000, 1024)
    assert e.value.code == "instruction_too_long"


def test_invalid_utf8_rejected():
    raw = b"\x00\x01\x00\x00" + struct.pack("<I", 4) + b"\xff\xfeA\x00"
    with pytest.raises(InstructionError, match="not valid UTF-8") as e:
        validate_instruction(cdr_string_payload(raw), 1024)
    assert e.value.code == "instruction_bad_utf8"


@pytest.mark.parametrize("raw", [b"", b"\x00\x01\x00\x00", b"\x00\x01\x00\x00" +
                                 struct.pack("<I", 99) + b"ab\x00"])
def test_malformed_cdr(raw):
    with pytest.raises(InstructionError) as e:
        cdr_string_payload(raw)
    assert e.value.code == "instruction_malformed"
