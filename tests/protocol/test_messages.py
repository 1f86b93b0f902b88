"""Message objects validate every invariant at construction, with a specific error."""

import pytest

import protocol
from protocol.errors import (
    DaftcError,
    EnumValueError,
    FieldRangeError,
    FieldTypeError,
    FlagBitsError,
    LengthError,
    ProtocolError,
    UnknownMessageError,
)


def _cmd(**over: object) -> protocol.Command:
    kw: dict[str, object] = {
        "robot": 1, "seq": 1, "duty_left": 0, "duty_right": 0, "flags": 1, "expiry_ms": 100
    }
    kw.update(over)
    return protocol.Command(**kw)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("field", "value", "lo", "hi"),
    [("duty_left", 256, -255, 255), ("duty_right", -256, -255, 255), ("robot", 32, 0, 31),
     ("seq", 65536, 0, 65535), ("expiry_ms", 0, 1, 1000), ("expiry_ms", 1001, 1, 1000)],
)
def test_range_errors_name_message_field_and_bounds(field: str, value: int, lo: int, hi: int) -> None:
    with pytest.raises(FieldRangeError) as info:
        _cmd(**{field: value})
    err = info.value
    assert (err.message_name, err.field, err.value, err.lo, err.hi) == ("COMMAND", field, value, lo, hi)
    assert f"COMMAND.{field}={value}" in str(err)


@pytest.mark.parametrize("value", [1.0, "1", True, None])
def test_non_integers_are_type_errors(value: object) -> None:
    with pytest.raises(FieldTypeError):
        _cmd(duty_left=value)


def test_undefined_flag_bits_are_refused() -> None:
    with pytest.raises(FlagBitsError):
        _cmd(flags=0x04)
    assert _cmd(flags=protocol.CommandFlags.ENABLE | protocol.CommandFlags.ESTOP).flags == 3


def test_enum_fields_take_only_enum_values() -> None:
    base = {"protocol_version": 1, "schema_hash": 0, "build_id": 0, "capabilities": 0, "max_robots": 0}
    with pytest.raises(EnumValueError):
        protocol.Ready(role=3, **base)
    assert protocol.Ready(role=protocol.Role.GATEWAY, **base).role == 1


def test_bytes_fields_need_exact_length() -> None:
    with pytest.raises(FieldTypeError):
        protocol.RobotAddress(robot=1, address=b"abcd")
    assert protocol.RobotAddress(robot=1, address=b"abcde").pack() == b"\x01abcde"


def test_every_error_is_in_the_one_hierarchy() -> None:
    for exc in (FieldRangeError, FieldTypeError, EnumValueError, FlagBitsError, LengthError,
                UnknownMessageError):
        assert issubclass(exc, ProtocolError) and issubclass(exc, DaftcError)


def test_explicit_decode_raises_specific_errors() -> None:
    with pytest.raises(UnknownMessageError):
        protocol.decode_payload(0x55, b"")
    with pytest.raises(LengthError):
        protocol.decode_payload(0x10, b"\x00" * 9)
    with pytest.raises(UnknownMessageError):
        protocol.decode_radio(b"\x01\x01\x00\x00\x00\x00")  # HELLO is serial only
    with pytest.raises(ProtocolError):
        protocol.encode_radio(protocol.Hello(protocol_version=1, schema_hash=0))


def test_radio_leg_drops_the_robot_field_and_fits_the_budget() -> None:
    msg = _cmd(robot=9)
    body = protocol.encode_radio(msg)
    assert body[0] == 0x10 and len(body) == len(msg.pack())  # id replaces robot
    assert protocol.decode_radio(body, robot=9) == msg
    for cls in protocol.RADIO_CLASSES.values():
        assert cls.RADIO_BODY_SIZE + protocol.RADIO_AUTH_TRAILER <= protocol.RADIO_MAX_PAYLOAD == 32
