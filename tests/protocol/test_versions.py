"""What stays frozen across protocol versions, and which version counts (protocol/README.md).

Frozen: the 0x00 delimiter and COBS, the CRC (its parameters, big-endian at the end), the raw
header ``version:u8 msg_id:u8``, READY's id 0x02 and its first 5 payload bytes
``protocol_version:u8 schema_hash:u32``.  The values below are written out on purpose: they are
not derived from definition.yaml, so a change to the definition that touches them fails here.
"""

from __future__ import annotations

import struct

import pytest

import protocol
from protocol.codec import decode_radio, radio_ready_prefix
from protocol.errors import LengthError
from protocol.framing import build_frame, cobs_decode, crc16
from protocol.schema import load_definition

V = protocol.PROTOCOL_VERSION
OTHER = (V % 255) + 1


def test_frozen_items_are_what_the_readme_states() -> None:
    defn = load_definition()
    assert defn.framing["delimiter"] == 0x00
    assert defn.framing["crc"] == "CRC-16/IBM-3740"
    assert defn.framing["crc_check"] == 0x29B1 == crc16(b"123456789")
    assert defn.framing["crc_byte_order"] == "big"
    ready = next(m for m in defn.messages if m.name == "READY")
    assert ready.id == 0x02 and ready.frozen_prefix == 5
    prefix = [(f.name, f.type) for f in ready.fields[:2]]
    assert prefix == [("protocol_version", "u8"), ("schema_hash", "u32")]
    assert "radio" in ready.legs and "serial" in ready.legs
    # the raw header: version, id, payload, CRC-16 big-endian over all before it
    raw = cobs_decode(build_frame(7, 0x33, b"\x00\x01")[:-1])
    assert raw[:4] == bytes((7, 0x33, 0x00, 0x01))
    assert raw[4:] == crc16(raw[:4]).to_bytes(2, "big")


@pytest.mark.parametrize("extra", [0, 1, 8, 15, 55])
def test_a_foreign_ready_of_any_length_names_its_version(extra: int) -> None:
    payload = struct.pack("<BI", OTHER, 0xDEADBEEF) + bytes(range(1, extra + 1))
    dec = protocol.FrameDecoder()
    assert dec.feed(build_frame(OTHER, 0x02, payload)) == []
    assert dec.counters["version"] == 1 and dec.errors == 1
    assert dec.foreign_ready == (OTHER, 0xDEADBEEF)


def test_a_foreign_ready_too_short_for_the_prefix_is_only_counted() -> None:
    dec = protocol.FrameDecoder()
    assert dec.feed(build_frame(OTHER, 0x02, bytes((OTHER, 1, 2, 3)))) == []
    assert dec.counters["version"] == 1 and dec.foreign_ready is None


def test_a_foreign_frame_of_another_id_records_nothing() -> None:
    dec = protocol.FrameDecoder()
    dec.feed(build_frame(OTHER, 0x01, struct.pack("<BI", OTHER, 0xDEADBEEF)))  # a v2 HELLO
    assert dec.counters["version"] == 1 and dec.foreign_ready is None


def test_the_header_byte_is_the_version_that_counts() -> None:
    dec = protocol.FrameDecoder()
    # header v1, a HELLO whose field says another version: a good v1 HELLO (the field is not looked at)
    msgs = dec.feed(build_frame(V, 0x01, struct.pack("<BI", OTHER, protocol.SCHEMA_HASH)))
    assert msgs == [protocol.Hello(protocol_version=OTHER, schema_hash=protocol.SCHEMA_HASH)]
    # header v2, the field says v1: another version, counted and dropped
    assert dec.feed(build_frame(OTHER, 0x01, struct.pack("<BI", V, protocol.SCHEMA_HASH))) == []
    assert dec.counters["version"] == 1 and dec.counters["frames"] == 1


def test_radio_ready_prefix_reads_a_ready_of_any_version() -> None:
    ours = protocol.Ready(protocol_version=V, schema_hash=protocol.SCHEMA_HASH, build_id=1, role=2,
                          capabilities=0, max_robots=0).pack_radio()
    assert radio_ready_prefix(ours) == (V, protocol.SCHEMA_HASH)
    theirs = bytes((0x02,)) + struct.pack("<BI", OTHER, 0x01020304) + bytes(14)  # 20 bytes: a v2 READY
    with pytest.raises(LengthError):
        decode_radio(theirs)
    assert radio_ready_prefix(theirs) == (OTHER, 0x01020304)
    assert radio_ready_prefix(theirs[:6]) == (OTHER, 0x01020304)
    assert radio_ready_prefix(theirs[:5]) is None  # too short for the prefix
    assert radio_ready_prefix(b"\x11" + theirs[1:]) is None  # not a READY
    assert radio_ready_prefix(b"") is None
