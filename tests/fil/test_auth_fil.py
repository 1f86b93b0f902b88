"""Authenticated radio v2 on the real images (issue 15): robot.elf provisioned with a key in its
EEPROM (`daftc keys eeprom`'s image, loaded by the harness's --eeprom), gateway.elf relaying units
it cannot check, and an attacker's units injected through the gateway's serial input (the
script's bytes): a COMMAND_BATCH carries whatever units it is given, so forged, replayed,
reordered-beyond-window and bit-flipped units go out on the air as GROUP packets exactly as a
rogue transmitter would send them.

What is observable from outside the AVRs, and asserted: the robot's PWM only ever takes genuine
duties in counter order (never an attack unit's, never an older one), its UPLINKs open with the
host's key, and their last_command_seq names only genuine units; the robot's own refusal count
travels in its UPLINKs (TELEMETRY_V2.auth_failures, covered by the tag) and grows with the
attack.  A robot provisioned with another key still answers in its slot (at most 10 Hz), so the
host names it (UnitAuth.wrong_key_problem).  The exact per-kind counts are asserted on the
emulator's robots (tests/auth/test_emulator_auth.py), which run the same logic.
"""

from __future__ import annotations

import random
from pathlib import Path

import pytest

import protocol
from host.keys import eeprom_image
from host.link.auth import RobotKey
from host.link.secure import UnitAuth, ctr_lo
from protocol import radio_v2
from protocol.framing import build_frame
from protocol.messages import TelemetryV2
from sim_robot import fil

KEY = RobotKey(0, bytes.fromhex("000102030405060708090a0b0c0d0e0f"))
ENABLE = int(protocol.CommandFlags.ENABLE)
EMPTY = bytes([radio_v2.NO_ROBOT]) + b"\x00" * (radio_v2.UNIT_SIZE - 1)


def _covered(left: int, right: int, robot: int = 0, expiry: int = 200) -> bytes:
    return bytes([robot]) + left.to_bytes(2, "little", signed=True) + right.to_bytes(
        2, "little", signed=True) + bytes([ENABLE]) + expiry.to_bytes(2, "little")


def _batch(units: list[bytes], first: bool) -> bytes:
    cells = units + [EMPTY] * (radio_v2.BATCH_UNITS - len(units))
    payload = bytes([radio_v2.BATCH_FIRST if first else 0]) + b"".join(cells)
    return build_frame(protocol.PROTOCOL_VERSION, radio_v2.MSG_COMMAND_BATCH, payload)


def _flip(unit: bytes, rng: random.Random) -> bytes:
    b = bytearray(unit)
    i = rng.randrange(len(b) * 8)
    b[i // 8] ^= 1 << (i % 8)
    return bytes(b)


def test_a_provisioned_robot_obeys_only_genuine_units(fil_built: None, tmp_path: Path) -> None:
    image = tmp_path / "r0.eeprom"
    image.write_bytes(eeprom_image(0, KEY))
    host = UnitAuth({0: KEY}, [0])
    rng = random.Random(15)
    script = fil.session([0])
    genuine: dict[tuple[int, int], int] = {}   # duties -> ctr_lo
    sent_genuine: list[bytes] = []
    held: list[bytes] = []                     # sealed, kept back to be sent 40+ counters late
    attack_duties = {(201, -201), (150, -150), (170, -170), (222, -222)}
    kinds = ["forged", "replayed", "beyond_window", "bit_flipped", "v1_command"]
    injected = dict.fromkeys(kinds, 0)
    ticks = 44
    controls: set[tuple[int, int]] = set()
    for k in range(ticks):
        at = fil.ms(40 + 10 * k)
        if k == 24:  # 1 000 units lost in a row: the robot must still follow
            for _ in range(1000):
                host.seal_command(_covered(1, 1))
        if k == 2:  # sealed, kept back, then 40 counters lost: it arrives beyond the window
            held.append(host.seal_command(_covered(150, -150)))
            for _ in range(40):
                host.seal_command(_covered(1, 1))
        left = 40 + k
        unit = host.seal_command(_covered(left, -left))
        genuine[(left, -left)] = ctr_lo(unit)
        sent_genuine.append(unit)
        script.raw(at, _batch([unit], first=True))
        # the attack 5 ms later: after this tick's slot (two batches back to back overrun the
        # gateway's serial handling, and the second would mostly never reach the air)
        burst = b""
        if k in (8, 19, 33):  # control: genuine units on the attack's path are obeyed
            late = host.seal_command(_covered(90 + k, -90))
            genuine[(90 + k, -90)] = ctr_lo(late)
            controls.add((90 + k, -90))
            burst += _batch([late], first=False)
        elif k >= 3:
            kind = kinds[k % len(kinds)]
            injected[kind] += 1
            if kind == "forged":
                bad = _covered(201, -201) + rng.randrange(1 << 16).to_bytes(2, "little") + rng.randbytes(4)
                burst += _batch([bad], first=False)
            elif kind == "replayed":
                burst += _batch([sent_genuine[rng.randrange(len(sent_genuine) - 1)]], first=False)
            elif kind == "beyond_window":
                burst += _batch([held[0]], first=False)
            elif kind == "bit_flipped":
                burst += _batch([_flip(host.seal_command(_covered(170, -170)), rng)], first=False)
            else:  # a v1 COMMAND (no tag) with a far newer seq
                seq = (ctr_lo(unit) + 100) & 0xFFFF  # newer than any genuine one so far
                burst += protocol.encode_frame(fil.command(0, seq, 222, -222))
        if burst:
            script.raw(at + fil.ms(5), burst)
    log = fil.run(script, robots=1, until_ms=40 + 10 * ticks + 30,
                  extra=("--eeprom", f"0:{image}"))

    pwm = [(left, right) for _, left, right in log.pwm(0)]
    moving = [p for p in pwm if p != (0, 0)]
    assert moving, "the provisioned robot never obeyed a genuine unit"
    assert not set(moving) & attack_duties
    assert set(moving) <= set(genuine)
    order = [genuine[p] for p in moving]  # ctr_lo: no wrap in this run
    assert order == sorted(order), "an older (replayed) unit was applied"
    # the genuine units after the 1 000-unit gap are obeyed too
    assert max(left for left, _ in moving) >= 40 + ticks - 3
    # the gateway drops some back-to-back batches (its CPU), so not every control gets through
    assert controls & set(moving), "the attack's path (a second batch 5 ms later) never reached the air"
    assert all(v > 0 for v in injected.values())

    uplinks = [m for _, m in log.messages(TelemetryV2)]
    assert len(uplinks) >= ticks // 2
    opened = [host.open_uplink(protocol.encode_payload(m)) for m in uplinks]
    assert all(o.ok for o in opened), [o.opened.status for o in opened]
    seqs = {m.last_command_seq for m in uplinks}
    assert seqs <= set(genuine.values()) | {0}
    # what the robot refused, reported in its (authenticated) uplinks: it grows with the attack,
    # never past what was sent at it (a few genuine units at boot, before its reservation, too)
    failures = [m.auth_failures for m in uplinks]
    assert failures == sorted(failures)  # no wrap in this run
    assert 0 < failures[-1] <= sum(injected.values()) + 5
    assert host.robot_reported[0] == failures[-1]


def test_a_robot_provisioned_with_another_key_obeys_nothing(fil_built: None, tmp_path: Path) -> None:
    """The robot's key is not the host's: every unit fails its tag, the robot never drives; it
    still answers in its slot (at most every 100 ms), and its uplinks fail the host's key, so the
    host names the robot."""
    image = tmp_path / "r0.eeprom"
    image.write_bytes(eeprom_image(0, RobotKey(0, bytes(16 * [0x5A]))))
    host = UnitAuth({0: KEY}, [0])
    script = fil.session([0])
    for k in range(26):
        script.raw(fil.ms(40 + 10 * k), _batch([host.seal_command(_covered(60, -60))], first=True))
    log = fil.run(script, robots=1, until_ms=330, extra=("--eeprom", f"0:{image}"))
    assert [p for _, *p in log.pwm(0) if tuple(p) != (0, 0)] == []
    uplinks = [m for _, m in log.messages(TelemetryV2)]
    assert 2 <= len(uplinks) <= 3  # 26 refused units over 260 ms: one uplink per 100 ms at most
    assert not any(host.open_uplink(protocol.encode_payload(m)).ok for m in uplinks)
    assert host.wrong_key_robots(min_units=2) == [0]
    assert host.wrong_key_problem(0).startswith("robot 0: its uplinks fail authentication: wrong key?")
    failures = [m.auth_failures for m in uplinks]
    assert failures == sorted(failures) and failures[-1] >= 10


@pytest.mark.parametrize("robots", [1, 4])
@pytest.mark.parametrize("keyed", [False, True])
def test_every_slot_s_uplink_is_relayed(fil_built: None, tmp_path: Path, robots: int,
                                        keyed: bool) -> None:
    """bench/auth_fil.py's traffic for 0.3 s: every robot's UPLINK reaches the host in every
    tick's slot, and every command reaches the PWM.  The robot times its UPLINK from when it read
    the GROUP packet; once it read it ~50 us after its end (the direct receive path), a lone
    robot's UPLINK went on air before the gateway listened (0 of 26 relayed; with a 200 us guard
    ~80 %): robot_main.cpp's UPLINK_SLOT_GUARD_US is what this pins."""
    from bench.auth_fil import keyed_harness, traffic

    auth, extra = keyed_harness(robots, tmp_path) if keyed else (None, [])
    script, sent = traffic(0.3, auth, robots)
    log = fil.run(script, robots=robots, until_ms=350, threads=2, extra=tuple(extra))
    uplinks = [m for _, m in log.messages(TelemetryV2)]
    assert len(uplinks) == len(sent), f"{len(uplinks)} of {len(sent)} UPLINKs relayed"
    for r in range(robots):
        assert sum(1 for m in uplinks if m.robot == r) == len(sent) // robots
    if auth is not None:
        assert all(auth.open_uplink(protocol.encode_payload(m)).ok for m in uplinks)
    applied = {(left, right) for r in range(robots) for _, left, right in log.pwm(r)}
    assert all((c.duty_left, c.duty_right) in applied for _, c in sent)
