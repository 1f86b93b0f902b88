"""host/link/secure.py UnitAuth: the host's session layer for radio v2 units (issue 15)."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from host.keys import generate, read_key_file, state_path
from host.link.auth import RESERVE_BLOCK, Endpoint, RobotKey
from host.link.errors import AuthError
from host.link.secure import UnitAuth, ctr_lo, session_hooks


def _covered(robot: int) -> bytes:
    return bytes([robot, 10, 0, 10, 0, 1, 100, 0])


def test_the_host_counters_survive_a_host_restart(tmp_path: Path) -> None:
    keys = tmp_path / "lab.keys"
    generate(keys, [1, 2])
    a = UnitAuth.from_key_file(keys, [1, 2])
    assert state_path(keys).exists()  # reserved before the first counter was used
    assert stat.S_IMODE(os.stat(state_path(keys)).st_mode) == 0o600
    for _ in range(10):
        a.seal_command(_covered(1))
    a.save()
    b = UnitAuth.from_key_file(keys, [1, 2])  # a new host process
    first = b.seal_command(_covered(1))
    # the new counter is beyond everything the first process could have used
    robot = Endpoint(1, read_key_file(keys)[1].key, host=False)
    opened = robot.open(first)
    assert opened.ok and opened.counter is not None and opened.counter >= RESERVE_BLOCK


def test_seal_and_open_reject_bad_input_naming_the_robot() -> None:
    ua = UnitAuth({3: RobotKey(3, b"\x03" * 16)}, [3])
    with pytest.raises(AuthError, match="8 or 14 bytes"):
        ua.seal_command(b"\x03\x00")
    with pytest.raises(AuthError, match="robot 4"):
        ua.seal_command(_covered(4))
    with pytest.raises(AuthError, match="robot 4"):
        ua.next_seq(4)
    assert not ua.open_uplink(b"\x03" * 12).ok  # short: counted
    assert not ua.open_uplink(bytes([9]) + bytes(30)).ok  # a robot outside the team: counted
    assert ua.security()["too_short"] == 1 and ua.security()["foreign"] == 1


def test_next_seq_is_the_ctr_lo_of_the_next_sealed_unit() -> None:
    ua = UnitAuth({3: RobotKey(3, b"\x03" * 16)}, [3])
    for _ in range(5):
        want = ua.next_seq(3)
        assert ctr_lo(ua.seal_command(_covered(3))) == want


def test_session_hooks() -> None:
    assert session_hooks(None) == {}
    ua = UnitAuth({3: RobotKey(3, b"\x03" * 16)}, [3])
    hooks = session_hooks(ua)
    unit = hooks["seal"](3, _covered(3))  # type: ignore[operator]
    assert len(unit) == 14 and unit[:8] == _covered(3)
    assert hooks["open_uplink"](3, bytes([3]) + bytes(30)) is False  # type: ignore[operator]


def test_what_the_robots_report_refusing_is_summed_across_the_wrap() -> None:
    key = RobotKey(4, b"\x04" * 16)
    ua = UnitAuth({4: key}, [4])
    robot = Endpoint(4, key, host=False)

    def uplink(failures: int) -> bytes:
        covered = bytes([4]) + bytes(23) + bytes([failures])
        return robot.seal(covered, 31)

    assert ua.open_uplink(uplink(250)).ok  # the robot counted 250 since its boot
    assert ua.robot_reported[4] == 250
    assert ua.open_uplink(uplink(3)).ok  # wrapped: 9 more
    assert ua.robot_reported[4] == 259
    forged = bytearray(uplink(200))
    forged[24] ^= 0x40  # the count is covered by the tag: a changed one is refused, not summed
    assert not ua.open_uplink(bytes(forged)).ok
    assert ua.robot_reported[4] == 259
    assert ua.security()["robot_reported"] == 259
    seen: list[tuple[int, bool]] = []
    ua.observer = lambda payload, ok: seen.append((payload[24], ok))
    assert not ua.open_uplink(bytes(forged)).ok and ua.open_uplink(uplink(5)).ok
    assert seen == [(200 ^ 0x40, False), (5, True)]


def test_a_robot_whose_uplinks_all_fail_is_named_without_key_material() -> None:
    ua = UnitAuth({3: RobotKey(3, b"\x03" * 16)}, [3])
    other = Endpoint(3, RobotKey(3, b"\x07" * 16), host=False)
    for _ in range(4):
        assert not ua.open_uplink(other.seal(bytes([3]) + bytes(24), 31)).ok
    assert ua.wrong_key_robots() == []  # 4 < WRONG_KEY_MIN_UPLINKS
    assert not ua.open_uplink(other.seal(bytes([3]) + bytes(24), 31)).ok
    assert ua.wrong_key_robots() == [3]
    text = ua.wrong_key_problem(3)
    assert text.startswith("robot 3: its uplinks fail authentication: wrong key?")
    assert "0303" not in text and "0707" not in text
