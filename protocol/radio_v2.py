"""Radio schedule v2 (issue 14): the reference Python codec of its units and packets.

Specified in protocol/README.md ("Radio leg v2"); the firmware's twin is
firmware/src/logic/radio_v2.*; both are checked against protocol/vectors/radio_v2.json
(``python -m protocol.radio_v2 [--check]`` rewrites or checks it).  On the wire since protocol
version 2: the host sends COMMAND_BATCH (host/link/session.py) and the emulator runs it.

Layouts (little-endian):

* command unit, 14 bytes: robot:u8 duty_left:i16 duty_right:i16 flags:u8 expiry_ms:u16
  | ctr_lo:u16 tag:4 (the 6-byte authentication trailer; ctr_lo is the command's seq);
* COMMAND_BATCH serial payload (id 0x14), 57 bytes: flags:u8 (bit 0 FIRST) + 4 units
  (robot 0xFF = unused);
* GROUP radio body (id 0x13), 18 or 32 bytes: id window_us:u16 slot0:u8 + 1 or 2 units;
* UPLINK radio body (id 0x15), 32 bytes: id robot:u8 + the 23 TELEMETRY radio field bytes
  + auth_failures:u8 (what the robot refused for authentication, wraps) + ctr_lo:u16 + tag:4;
  the tag covers robot..auth_failures (25 bytes);
* TELEMETRY_V2 serial payload (id 0x16), 31 bytes: the UPLINK after its id, verbatim.

Errors: :class:`protocol.errors.FieldRangeError` for a field out of range,
:class:`protocol.errors.LengthError` for a body of the wrong size and
:class:`protocol.errors.UnknownMessageError` for another id.
"""

from __future__ import annotations

import argparse
import json
import struct
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from protocol.codec import decode_radio, encode_radio
from protocol.errors import FieldRangeError, LengthError, UnknownMessageError
from protocol.messages import CommandFlags, Telemetry

AUTH_TRAILER = 6
UNIT_BODY = 8
UNIT_SIZE = UNIT_BODY + AUTH_TRAILER
NO_ROBOT = 0xFF
NO_SLOT = 0xFF
MSG_GROUP = 0x13
MSG_COMMAND_BATCH = 0x14
MSG_UPLINK = 0x15
MSG_TELEMETRY_V2 = 0x16
GROUP_HEADER = 4
UNITS_PER_GROUP = 2
GROUP_MAX = GROUP_HEADER + UNITS_PER_GROUP * UNIT_SIZE
TELEMETRY_FIELDS = 23
UPLINK_COVERED = 1 + TELEMETRY_FIELDS + 1  # robot, the telemetry fields, auth_failures
UPLINK_SIZE = 1 + UPLINK_COVERED + AUTH_TRAILER
BATCH_UNITS = 4
BATCH_FIRST = 0x01
BATCH_PAYLOAD = 1 + BATCH_UNITS * UNIT_SIZE
TELEMETRY_V2_PAYLOAD = UPLINK_SIZE - 1
SLOT_US = 370

_UNIT = struct.Struct("<BhhBHH4s")
_FLAGS_MASK = int(CommandFlags.ENABLE) | int(CommandFlags.ESTOP)
VECTORS = Path(__file__).parent / "vectors" / "radio_v2.json"


def _check(name: str, value: int, lo: int, hi: int) -> None:
    if not lo <= value <= hi:
        raise FieldRangeError(f"radio v2 {name}={value} outside {lo}..{hi}", name, value, lo, hi)


@dataclass(frozen=True)
class CommandUnit:
    """One robot's command with its authentication trailer (14 bytes on the wire)."""

    robot: int
    duty_left: int
    duty_right: int
    flags: int
    expiry_ms: int
    ctr_lo: int
    tag: bytes = b"\x00\x00\x00\x00"

    def check(self) -> None:
        _check("robot", self.robot, 0, 31)
        _check("duty_left", self.duty_left, -255, 255)
        _check("duty_right", self.duty_right, -255, 255)
        _check("flags", self.flags & ~_FLAGS_MASK, 0, 0)
        _check("expiry_ms", self.expiry_ms, 1, 1000)
        _check("ctr_lo", self.ctr_lo, 0, 0xFFFF)
        if len(self.tag) != 4:
            raise LengthError("radio v2 tag", 4, len(self.tag))

    def encode(self) -> bytes:
        self.check()
        return _UNIT.pack(
            self.robot, self.duty_left, self.duty_right, self.flags, self.expiry_ms, self.ctr_lo, self.tag
        )

    @classmethod
    def decode(cls, data: bytes) -> CommandUnit:
        if len(data) != UNIT_SIZE:
            raise LengthError("radio v2 command unit", UNIT_SIZE, len(data))
        u = cls(*_UNIT.unpack(data))
        u.check()
        return u


def group_pack(units: list[CommandUnit], slot0: int, window_us: int) -> bytes:
    """A GROUP radio body of 1 or 2 units."""
    if not 1 <= len(units) <= UNITS_PER_GROUP:
        raise LengthError("GROUP units", UNITS_PER_GROUP, len(units))
    _check("slot0", slot0, 0, 0xFF)
    _check("window_us", window_us, 0, 0xFFFF)
    return struct.pack("<BHB", MSG_GROUP, window_us, slot0) + b"".join(u.encode() for u in units)


def group_unpack(body: bytes) -> tuple[int, int, list[CommandUnit]]:
    """(slot0, window_us, units) of a GROUP radio body."""
    if not body:
        raise LengthError("radio body", 1, 0)
    if body[0] != MSG_GROUP:
        raise UnknownMessageError(body[0], "radio")
    if len(body) not in (GROUP_HEADER + UNIT_SIZE, GROUP_MAX):
        raise LengthError("GROUP body", GROUP_MAX, len(body))
    _, window_us, slot0 = struct.unpack_from("<BHB", body)
    n = (len(body) - GROUP_HEADER) // UNIT_SIZE
    units = [
        CommandUnit.decode(body[GROUP_HEADER + j * UNIT_SIZE : GROUP_HEADER + (j + 1) * UNIT_SIZE])
        for j in range(n)
    ]
    return slot0, window_us, units


def batch_pack(units: list[CommandUnit | None], first: bool) -> bytes:
    """A COMMAND_BATCH serial payload: up to 4 units, None = unused (robot 0xFF, zeros)."""
    if len(units) > BATCH_UNITS:
        raise LengthError("COMMAND_BATCH units", BATCH_UNITS, len(units))
    cells = list(units) + [None] * (BATCH_UNITS - len(units))
    empty = bytes([NO_ROBOT]) + b"\x00" * (UNIT_SIZE - 1)
    return bytes([BATCH_FIRST if first else 0]) + b"".join(empty if u is None else u.encode() for u in cells)


def batch_unpack(payload: bytes) -> tuple[bool, list[CommandUnit | None]]:
    """(first, units) of a COMMAND_BATCH payload; None for an unused unit."""
    if len(payload) != BATCH_PAYLOAD:
        raise LengthError("COMMAND_BATCH", BATCH_PAYLOAD, len(payload))
    _check("flags", payload[0] & ~BATCH_FIRST, 0, 0)
    cells = [payload[1 + j * UNIT_SIZE : 1 + (j + 1) * UNIT_SIZE] for j in range(BATCH_UNITS)]
    return bool(payload[0] & BATCH_FIRST), [
        None if c[0] == NO_ROBOT else CommandUnit.decode(c) for c in cells
    ]


def uplink_pack(robot: int, telemetry: Telemetry, ctr_lo: int, tag: bytes,
                auth_failures: int = 0) -> bytes:
    """An UPLINK radio body: the TELEMETRY radio fields behind id + robot, the robot's
    authentication-failure count (mod 256), then the trailer."""
    _check("robot", robot, 0, 31)
    _check("ctr_lo", ctr_lo, 0, 0xFFFF)
    _check("auth_failures", auth_failures, 0, 0xFF)
    if len(tag) != 4:
        raise LengthError("radio v2 tag", 4, len(tag))
    fields = encode_radio(telemetry)[1:]
    return (bytes([MSG_UPLINK, robot]) + fields + bytes([auth_failures])
            + struct.pack("<H", ctr_lo) + tag)


def uplink_auth_failures(body: bytes) -> int:
    """The auth_failures byte of an UPLINK radio body (checked like :func:`uplink_unpack`)."""
    uplink_unpack(body)
    return body[1 + UPLINK_COVERED - 1]


def uplink_unpack(body: bytes) -> tuple[Telemetry, int, bytes]:
    """(telemetry with its robot, ctr_lo, tag) of an UPLINK radio body (its auth_failures:
    :func:`uplink_auth_failures`)."""
    if not body:
        raise LengthError("radio body", 1, 0)
    if body[0] != MSG_UPLINK:
        raise UnknownMessageError(body[0], "radio")
    if len(body) != UPLINK_SIZE:
        raise LengthError("UPLINK body", UPLINK_SIZE, len(body))
    robot = body[1]
    _check("robot", robot, 0, 31)
    t = decode_radio(bytes([0x11]) + body[2 : 2 + TELEMETRY_FIELDS], robot=robot)
    assert isinstance(t, Telemetry)
    (ctr_lo,) = struct.unpack_from("<H", body, 1 + UPLINK_COVERED)
    return t, ctr_lo, bytes(body[-4:])


def telemetry_v2_payload(uplink: bytes) -> bytes:
    """The serial TELEMETRY_V2 payload the gateway relays for an UPLINK (its bytes after the id)."""
    uplink_unpack(uplink)
    return bytes(uplink[1:])


# ---- golden vectors --------------------------------------------------------------------------


def _sample_units() -> dict[str, CommandUnit]:
    enable = int(CommandFlags.ENABLE)
    return {
        "robot3": CommandUnit(3, 100, -100, enable, 200, 42, bytes.fromhex("11223344")),
        "robot4": CommandUnit(4, 40, -40, enable, 200, 7),
        "robot9": CommandUnit(9, 90, -90, enable, 200, 7),
        "robot2_estop": CommandUnit(2, 0, 0, int(CommandFlags.ESTOP), 1000, 0xFFFF),
        "robot5": CommandUnit(5, -255, 255, enable, 1, 0),
    }


def _sample_telemetry() -> Telemetry:
    return Telemetry(
        robot=6, seq=9, timestamp_ms=0, last_command_seq=77, accel_x=0, accel_y=0, accel_z=0,
        gyro_x=0, gyro_y=0, gyro_z=0, encoder_left=-5, encoder_right=0, battery=0, status=0,
    )  # fmt: skip


def vectors() -> dict[str, Any]:
    """The golden vectors (what radio_v2.json holds)."""
    u = _sample_units()
    valid: list[dict[str, str]] = [
        {"name": "unit/robot3", "hex": u["robot3"].encode().hex()},
        {"name": "unit/robot2_estop", "hex": u["robot2_estop"].encode().hex()},
        {"name": "group/two-units", "hex": group_pack([u["robot4"], u["robot9"]], 6, 1234).hex()},
        {"name": "group/one-unit-no-slot", "hex": group_pack([u["robot4"]], NO_SLOT, 0).hex()},
        {
            "name": "batch/first-with-holes",
            "hex": batch_pack([None, u["robot2_estop"], None, u["robot5"]], True).hex(),
        },
        {"name": "uplink/robot6", "hex": uplink_pack(6, _sample_telemetry(), 1, b"\x00" * 4, 3).hex()},
    ]
    valid.append(
        {"name": "telemetry_v2/robot6", "hex": telemetry_v2_payload(bytes.fromhex(valid[5]["hex"])).hex()}
    )
    two = bytes.fromhex(valid[2]["hex"])
    bad_duty = bytearray(two)
    bad_duty[GROUP_HEADER + 1 : GROUP_HEADER + 3] = struct.pack("<h", 256)
    up = bytes.fromhex(valid[5]["hex"])
    invalid = [
        {"name": "group/empty", "kind": "group", "hex": "", "error": "bad_length"},
        {"name": "group/17-bytes", "kind": "group", "hex": two[:17].hex(), "error": "bad_length"},
        {"name": "group/31-bytes", "kind": "group", "hex": two[:31].hex(), "error": "bad_length"},
        {"name": "group/command-id", "kind": "group", "hex": "10" + two[1:].hex(), "error": "unknown_id"},
        {"name": "group/duty-256", "kind": "group", "hex": bytes(bad_duty).hex(), "error": "range"},
        {"name": "uplink/31-bytes", "kind": "uplink", "hex": up[:31].hex(), "error": "bad_length"},
        {
            "name": "uplink/robot-32",
            "kind": "uplink",
            "hex": (up[:1] + b"\x20" + up[2:]).hex(),
            "error": "range",
        },
    ]
    return {"valid": valid, "invalid": invalid}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Write (or --check) protocol/vectors/radio_v2.json.")
    ap.add_argument("--check", action="store_true", help="exit 1 if the committed file differs")
    a = ap.parse_args(argv)
    text = json.dumps(vectors(), indent=1) + "\n"
    if a.check:
        if not VECTORS.exists() or VECTORS.read_text() != text:
            sys.stderr.write(f"{VECTORS} is out of date: run python -m protocol.radio_v2\n")
            return 1
        return 0
    tmp = VECTORS.with_suffix(".json.tmp")
    tmp.write_text(text)
    tmp.replace(VECTORS)
    return 0


if __name__ == "__main__":
    sys.exit(main())
