"""sim_robot.robot: the robot firmware's rules as the emulator runs them (the native build of
firmware/src/logic/robot.cpp + safety.cpp): newer seq, expiry, failsafe, E-STOP, ACK payloads."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import protocol
from sim_robot.robot import FirmwareParams, RobotFirmware

ENABLE = int(protocol.CommandFlags.ENABLE)
ESTOP = int(protocol.CommandFlags.ESTOP)
ST = protocol.TelemetryStatus
VECTORS = Path(protocol.__file__).parent / "vectors"


def body(seq: int, left: int = 100, right: int = -50, flags: int = ENABLE, expiry_ms: int = 100) -> bytes:
    return protocol.Command(
        robot=1, seq=seq, duty_left=left, duty_right=right, flags=flags, expiry_ms=expiry_ms
    ).pack_radio()


def at(fw: RobotFirmware, t_us: int, b: bytes | None = None) -> None:
    fw.update(t_us)
    if b is not None:
        fw.receive(b, t_us)


def test_seq_ordering_wraps() -> None:
    """The firmware's newer-seq rule (src/logic/seq.h), seen through the robot."""
    cases = ((0, 1, True), (65535, 0, True), (0, 32767, True), (0, 32768, False), (5, 5, False),
             (5, 4, False))
    for last, seq, newer in cases:
        fw = RobotFirmware(FirmwareParams())
        at(fw, 0, body(last))
        at(fw, 1000, body(seq, left=7))
        assert (fw.accepted, fw.duplicates) == ((2, 0) if newer else (1, 1)), (last, seq)


def test_time_is_the_robots_millis() -> None:
    """The firmware counts whole milliseconds since its boot: a command received at 12.7 ms of
    the emulator's time (boot at 0.5 ms) expires when millis() reaches 12 + expiry."""
    fw = RobotFirmware(FirmwareParams(), boot_us=500)
    at(fw, 12_700, body(1, expiry_ms=30))
    assert fw.next_deadline(12_700) == 500 + 42_000
    at(fw, 42_499)
    assert fw.driving
    at(fw, 42_500)
    assert not fw.driving and fw.expired


def test_boots_latched_and_an_enabled_command_drives() -> None:
    fw = RobotFirmware(FirmwareParams())
    assert fw.status & ST.FAILSAFE and fw.duties() == (0.0, 0.0)
    at(fw, 1000, body(7))
    assert fw.duties() == (pytest.approx(-50 / 255), pytest.approx(100 / 255))
    assert fw.status == ST.MOTORS_ENABLED


def test_duplicates_and_older_commands_are_suppressed() -> None:
    fw = RobotFirmware(FirmwareParams())
    at(fw, 0, body(10, left=100))
    at(fw, 5000, body(10, left=200))  # the gateway resending: same seq
    at(fw, 6000, body(9, left=250))  # stale
    assert fw.duty_left == 100 and fw.duplicates == 2 and fw.accepted == 1
    at(fw, 7000, body(11, left=30))
    assert fw.duty_left == 30 and fw.last_seq == 11


def test_expiry_stops_the_motors_at_its_time() -> None:
    fw = RobotFirmware(FirmwareParams(failsafe_ms=100))
    at(fw, 0, body(1, expiry_ms=30))
    assert fw.next_deadline(0) == 30_000
    at(fw, 29_999)
    assert fw.driving
    at(fw, 30_000)
    assert not fw.driving and fw.status & ST.COMMAND_EXPIRED
    assert not fw.status & ST.FAILSAFE  # the failsafe has not tripped yet
    at(fw, 40_000, body(2))
    assert fw.driving and not fw.status & ST.COMMAND_EXPIRED


@pytest.mark.parametrize("failsafe_ms", [100, 250])
def test_failsafe_trips_after_the_timeout_and_latches(failsafe_ms: int) -> None:
    fw = RobotFirmware(FirmwareParams(failsafe_ms=failsafe_ms))
    at(fw, 0, body(1, expiry_ms=1000))
    for t in range(10_000, failsafe_ms * 1000, 10_000):
        at(fw, t, body(1, expiry_ms=1000))  # the same command again does not feed the failsafe
    assert fw.driving
    assert fw.next_deadline(failsafe_ms * 1000 - 1) == failsafe_ms * 1000
    at(fw, failsafe_ms * 1000)
    assert not fw.driving and fw.status & ST.FAILSAFE
    at(fw, failsafe_ms * 1000 + 5000, body(2, flags=0))  # a newer command without enable: still latched
    assert not fw.driving and fw.status & ST.FAILSAFE
    at(fw, failsafe_ms * 1000 + 6000, body(3))  # with enable: unlatched
    assert fw.driving and not fw.status & ST.FAILSAFE


def test_estop_latches_until_an_enabled_command() -> None:
    fw = RobotFirmware(FirmwareParams())
    at(fw, 0, body(1))
    at(fw, 1000, protocol.Estop(reason=0).pack_radio())
    assert not fw.driving and fw.status & ST.ESTOP_LATCHED
    at(fw, 2000, body(1))  # a duplicate does not unlatch
    assert fw.status & ST.ESTOP_LATCHED
    at(fw, 3000, body(2, flags=ENABLE | ESTOP))  # the estop flag in a COMMAND latches too
    assert fw.status & ST.ESTOP_LATCHED and not fw.driving
    at(fw, 4000, body(3))
    assert fw.driving and not fw.status & ST.ESTOP_LATCHED


def test_ack_payload_is_ready_first_then_the_previous_sample() -> None:
    fw = RobotFirmware(FirmwareParams())
    first = protocol.decode_radio(fw.ack_payload, robot=1)
    assert isinstance(first, protocol.Ready) and first.role == protocol.Role.ROBOT
    at(fw, 12_000, body(5))
    fw.load_telemetry(12_000, (1, 2, 3, 4, 5, 6), (-7, 8))
    tel = protocol.decode_radio(fw.ack_payload, robot=1)  # validates every field's range
    assert isinstance(tel, protocol.Telemetry)
    assert (tel.timestamp_ms, tel.last_command_seq, tel.encoder_left, tel.encoder_right) == (12, 5, -7, 8)
    assert tel.battery == 120 and tel.status == ST.MOTORS_ENABLED


def test_radio_golden_vectors() -> None:
    """Every valid radio body for the robot is accepted, every invalid one counted and ignored."""
    valid = json.loads((VECTORS / "valid.json").read_text())["vectors"]
    for v in valid:
        if v["leg"] != "radio" or v["message"] not in ("COMMAND", "ESTOP"):
            continue
        fw = RobotFirmware(FirmwareParams())
        at(fw, 0, bytes.fromhex(v["body_hex"]))
        assert fw.bad_bodies == 0, v["name"]
        if v["message"] == "COMMAND":
            assert fw.accepted == 1 and fw.last_seq == v["fields"]["seq"], v["name"]
        else:
            assert fw.estops == 1 and fw.status & ST.ESTOP_LATCHED, v["name"]
    invalid = json.loads((VECTORS / "invalid.json").read_text())["vectors"]
    radio = [v for v in invalid if v["leg"] == "radio"]
    assert radio
    for v in radio:
        fw = RobotFirmware(FirmwareParams())
        at(fw, 0, bytes.fromhex(v["body_hex"]))
        assert fw.bad_bodies == 1 and fw.accepted == 0 and not fw.driving, v["name"]
