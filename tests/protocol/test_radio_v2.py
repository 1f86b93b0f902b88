"""Radio schedule v2's reference codec (protocol/radio_v2.py) and its golden vectors."""

from __future__ import annotations

import json

import pytest

from protocol import radio_v2 as v2
from protocol.errors import FieldRangeError, FrameError, LengthError, UnknownMessageError
from protocol.messages import CommandFlags


def _golden() -> dict[str, object]:
    return json.loads(v2.VECTORS.read_text())


def test_committed_vectors_are_what_the_codec_writes() -> None:
    assert v2.main(["--check"]) == 0
    assert _golden() == v2.vectors()


def test_layout_leaves_room_for_the_auth_trailer() -> None:
    assert v2.AUTH_TRAILER == 6
    assert v2.UNIT_SIZE == 14
    assert v2.GROUP_MAX == 32  # one nRF24L01 payload
    assert v2.UPLINK_SIZE == 32  # one nRF24L01 payload, full
    assert v2.BATCH_PAYLOAD == 57  # <= 60, one serial frame
    assert v2.TELEMETRY_V2_PAYLOAD == 31
    u = v2.CommandUnit(1, 2, 3, int(CommandFlags.ENABLE), 4, 0xBEEF, b"\xa1\x00\x00\xd4")
    b = u.encode()
    assert b[8:10] == b"\xef\xbe" and b[10:] == b"\xa1\x00\x00\xd4"


def test_new_ids_are_unused_in_v1() -> None:
    from protocol.messages import MESSAGE_CLASSES

    v1_ids = set(MESSAGE_CLASSES)
    for i in (v2.MSG_GROUP, v2.MSG_COMMAND_BATCH, v2.MSG_UPLINK, v2.MSG_TELEMETRY_V2):
        assert i not in v1_ids


def test_every_valid_vector_decodes_back_to_its_bytes() -> None:
    g = {v["name"]: bytes.fromhex(v["hex"]) for v in _golden()["valid"]}  # type: ignore[index]
    u = v2.CommandUnit.decode(g["unit/robot3"])
    assert (u.robot, u.duty_left, u.duty_right, u.expiry_ms, u.ctr_lo, u.tag) == (
        3, 100, -100, 200, 42, bytes.fromhex("11223344"),
    )  # fmt: skip
    assert u.encode() == g["unit/robot3"]
    assert v2.CommandUnit.decode(g["unit/robot2_estop"]).flags == int(CommandFlags.ESTOP)
    slot0, window, units = v2.group_unpack(g["group/two-units"])
    assert (slot0, window, [x.robot for x in units]) == (6, 1234, [4, 9])
    assert v2.group_pack(units, slot0, window) == g["group/two-units"]
    slot0, window, units = v2.group_unpack(g["group/one-unit-no-slot"])
    assert (slot0, window, len(units)) == (v2.NO_SLOT, 0, 1)
    first, cells = v2.batch_unpack(g["batch/first-with-holes"])
    assert first and cells[0] is None and cells[2] is None
    assert [c.robot for c in cells if c is not None] == [2, 5]
    assert v2.batch_pack(cells, first) == g["batch/first-with-holes"]
    t, ctr, tag = v2.uplink_unpack(g["uplink/robot6"])
    assert (t.robot, t.seq, t.last_command_seq, t.encoder_left, ctr, tag) == (6, 9, 77, -5, 1, b"\x00" * 4)
    assert v2.telemetry_v2_payload(g["uplink/robot6"]) == g["telemetry_v2/robot6"]
    assert v2.uplink_auth_failures(g["uplink/robot6"]) == 3  # the byte before the trailer
    assert g["uplink/robot6"][25] == 3 and len(g["telemetry_v2/robot6"]) == 31


@pytest.mark.parametrize("vector", json.loads(v2.VECTORS.read_text())["invalid"], ids=lambda v: v["name"])
def test_every_invalid_vector_is_refused_with_its_counter(vector: dict[str, str]) -> None:
    body = bytes.fromhex(vector["hex"])
    decode = v2.group_unpack if vector["kind"] == "group" else v2.uplink_unpack
    with pytest.raises((FrameError, FieldRangeError)) as err:
        decode(body)
    kind = "range" if isinstance(err.value, FieldRangeError) else err.value.kind
    assert kind == vector["error"]


def test_units_out_of_range_and_bad_sizes() -> None:
    enable = int(CommandFlags.ENABLE)
    for bad in (
        v2.CommandUnit(32, 0, 0, enable, 1, 0),
        v2.CommandUnit(0, 256, 0, enable, 1, 0),
        v2.CommandUnit(0, 0, -256, enable, 1, 0),
        v2.CommandUnit(0, 0, 0, 0x04, 1, 0),
        v2.CommandUnit(0, 0, 0, enable, 0, 0),
        v2.CommandUnit(0, 0, 0, enable, 1001, 0),
        v2.CommandUnit(0, 0, 0, enable, 1, 0x10000),
    ):
        with pytest.raises(FieldRangeError):
            bad.encode()
    with pytest.raises(LengthError):
        v2.CommandUnit(0, 0, 0, enable, 1, 0, b"\x00").encode()
    with pytest.raises(LengthError):
        v2.CommandUnit.decode(b"\x00" * 13)
    with pytest.raises(LengthError):
        v2.group_pack([], 0, 0)
    with pytest.raises(LengthError):
        v2.batch_pack([None] * 5, False)
    with pytest.raises(LengthError):
        v2.batch_unpack(b"\x00" * 56)
    with pytest.raises(FieldRangeError):
        v2.batch_unpack(b"\x02" + b"\xff" * 56)  # an undefined batch flag
    with pytest.raises(UnknownMessageError):
        v2.uplink_unpack(b"\x11" + b"\x00" * 31)
