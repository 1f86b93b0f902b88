"""protocol/codec.py's errors say which message, which leg and which sizes (issue 20 survivors).

A refused frame is counted by kind, and its error's text is what a user reads in a log or the
``daftc protocol decode`` output: it must name the message (or "radio body"), the leg the id is
unknown on, and the sizes. mutmut's survivors on codec.py were these texts (a name replaced by
None, the leg by "SERIAL", ...), and ``decode_radio``'s default robot.
"""

from __future__ import annotations

from typing import ClassVar

import pytest

import protocol
from protocol.codec import decode_payload, decode_radio, encode_frame, encode_radio
from protocol.errors import LengthError, ProtocolError, UnknownMessageError


def test_an_unknown_serial_id_names_the_serial_leg() -> None:
    with pytest.raises(UnknownMessageError) as info:
        decode_payload(0x55, b"")
    assert str(info.value) == "unknown message id 0x55 on the serial leg"
    assert info.value.msg_id == 0x55


def test_an_id_unknown_on_the_radio_names_the_radio_leg() -> None:
    with pytest.raises(UnknownMessageError) as info:
        decode_radio(bytes([protocol.Hello.MSG_ID]))  # HELLO is serial only
    assert str(info.value) == f"unknown message id 0x{protocol.Hello.MSG_ID:02X} on the radio leg"


def test_a_wrong_serial_length_names_the_message_and_both_sizes() -> None:
    good = protocol.Hello(protocol_version=1, schema_hash=5).pack()
    with pytest.raises(LengthError) as info:
        decode_payload(protocol.Hello.MSG_ID, good[:-1])
    assert str(info.value) == f"HELLO: payload is {len(good) - 1} bytes, the definition says {len(good)}"


def test_a_wrong_radio_length_names_the_message_and_both_sizes() -> None:
    body = encode_radio(protocol.Estop(reason=1))
    with pytest.raises(LengthError) as info:
        decode_radio(body + b"\x00")
    assert str(info.value) == f"ESTOP: payload is {len(body) + 1} bytes, the definition says {len(body)}"


def test_an_empty_radio_body_is_named_as_such() -> None:
    with pytest.raises(LengthError) as info:
        decode_radio(b"")
    assert str(info.value) == "radio body: payload is 0 bytes, the definition says 1"


class _RadioOnlyEstop(protocol.Estop):
    """An ESTOP as if it were carried on the radio only (no such message in the v1 definition)."""

    LEGS: ClassVar[tuple[str, ...]] = ("radio",)


def test_a_radio_only_message_has_no_serial_frame() -> None:
    with pytest.raises(ProtocolError) as info:
        encode_frame(_RadioOnlyEstop(reason=1))
    assert str(info.value) == "ESTOP is not carried on the serial leg"


def test_decode_radio_without_a_robot_fills_robot_0() -> None:
    tele = protocol.Telemetry(robot=9, seq=3, timestamp_ms=70, last_command_seq=9, accel_x=1, accel_y=2,
                              accel_z=3, gyro_x=4, gyro_y=5, gyro_z=6, encoder_left=-7, encoder_right=8,
                              battery=120, status=0)
    decoded = decode_radio(encode_radio(tele))
    assert decoded.robot == 0  # type: ignore[attr-defined]
