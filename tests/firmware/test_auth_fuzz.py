"""The robot's radio receive path, the structure-aware authenticated-unit target and the
gateway's radio relay paths (v1 and v2) survive a fixed libFuzzer run (firmware/fuzz/
fuzz_robot_radio.cpp, fuzz_auth_structured.cpp, fuzz_gateway_radio.cpp, fuzz_robot_v2_auth.cpp,
fuzz_gateway_v2_radio.cpp; clang++ with -fsanitize=fuzzer,address,undefined).  Their invariants
trap on a violation (see the sources)."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest
from fw_build import BUILD, make


@pytest.mark.parametrize(("target", "runs"), [("fuzz_robot_radio", 3000),
                                              ("fuzz_auth_structured", 3000),
                                              ("fuzz_gateway_radio", 300),  # a whole gateway each run
                                              ("fuzz_robot_v2_auth", 3000),
                                              ("fuzz_gateway_v2_radio", 200)])  # a v2 gateway each
def test_fixed_run(tmp_path: Path, target: str, runs: int) -> None:
    proc = make("fuzz")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    run = subprocess.run(
        [str(BUILD / "fuzz" / target), f"-runs={runs}", "-seed=1", "-max_len=1024",
         f"-artifact_prefix={tmp_path}/", str(corpus)],
        capture_output=True, text=True, timeout=300, check=False,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    assert f"Done {runs} runs" in run.stderr
    assert not list(tmp_path.glob("crash-*"))


COMMAND_BODY = bytes([16, 1, 0, 100, 0, 100, 0, 1, 100, 0])  # seq 1, duties 100, ENABLE, 100 ms


@pytest.mark.parametrize(("program", "reached", "applied"), [
    (bytes([0, 10]) + COMMAND_BODY, 1, 1),                   # sealed: past the MAC, applied
    (bytes([0, 10]) + COMMAND_BODY + bytes([1, 0]), 1, 1),   # + its replay: not a second time
    (bytes([7, 16]) + COMMAND_BODY + bytes(6), 0, 0),        # the body with a made-up trailer
    (bytes([4, 10]) + COMMAND_BODY + bytes([5, 0]), 1, 1),   # held back, then released
], ids=["sealed", "sealed_then_replayed", "made_up_trailer", "held_then_released"])
def test_the_structured_target_gets_past_the_mac(tmp_path: Path, program: bytes, reached: int,
                                                 applied: int) -> None:
    """Only a unit the harness sealed reaches the robot's body handler (and is applied once)."""
    proc = make("fuzz")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    seed = tmp_path / "seed"
    seed.write_bytes(program)
    run = subprocess.run(
        [str(BUILD / "fuzz" / "fuzz_auth_structured"), str(seed)],
        capture_output=True, text=True, timeout=120, check=False,
        env={**os.environ, "DAFTC_FUZZ_REPORT": "1"},
    )
    assert run.returncode == 0, run.stderr[-2000:]
    assert f"reached_robot={reached} applied={applied}" in run.stderr, run.stderr[-2000:]


def test_the_gateway_radio_target_relays_and_counts(tmp_path: Path) -> None:
    """Its seeds exercise both sides: genuine TELEMETRY relayed, and a garbage ACK payload counted
    (so the relay-path invariants are checked on real traffic)."""
    proc = make("fuzz")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    seed = tmp_path / "seed"
    seed.write_bytes(bytes([0x3F, 0x3F, 0, 5, 0xEE, 1, 2, 3, 4, 0x3F]))  # 32 ms, junk from robot 0, 32 ms
    run = subprocess.run([str(BUILD / "fuzz" / "fuzz_gateway_radio"), str(seed)],
                         capture_output=True, text=True, timeout=120, check=False,
                         env={**os.environ, "DAFTC_FUZZ_REPORT": "1"})
    assert run.returncode == 0, run.stderr[-2000:]
    line = next(x for x in run.stderr.splitlines() if x.startswith("telemetry="))
    fields = dict(kv.split("=") for kv in line.split())
    assert int(fields["telemetry"]) > 10 and int(fields["ack_errors"]) >= 1, line
    assert int(fields["transactions"]) > int(fields["telemetry"])


@pytest.mark.parametrize(("program", "applied", "auth_refused", "v1_refused"), [
    (bytes([0, 200, 100, 1]), 1, 0, 0),                       # sealed, in a GROUP: applied
    (bytes([0, 200, 100, 1, 1, 0]), 1, 1, 0),                 # + its replay: refused, counted
    (bytes([0, 200, 100, 1, 2, 0, 77]), 1, 1, 0),             # + a bit-flipped copy: refused
    (bytes([4, 1, 2, 0, 10, 10, 1, 5, 0]), 1, 0, 0),  # held, released late: opens, older: stale
    (bytes([6, 10]) + bytes(range(10)), 0, 0, 1),             # a v1 COMMAND: refused
], ids=["sealed", "replayed", "bit_flipped", "held_then_released", "v1_command"])
def test_the_wired_v2_target_gets_past_the_mac(tmp_path: Path, program: bytes, applied: int,
                                               auth_refused: int, v1_refused: int) -> None:
    """fuzz_robot_v2_auth (Robot::on_group through the keyed RobotAuth): a sealed unit is applied,
    its replay and a bit-flipped copy are refused and counted, a v1 COMMAND is refused."""
    proc = make("fuzz")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    seed = tmp_path / "program"
    seed.write_bytes(program)
    run = subprocess.run([str(BUILD / "fuzz" / "fuzz_robot_v2_auth"), str(seed)],
                         capture_output=True, text=True, timeout=120, check=False,
                         env={**os.environ, "DAFTC_FUZZ_REPORT": "1"})
    assert run.returncode == 0, run.stderr[-2000:]
    assert f"applied={applied} auth_refused={auth_refused} v1_refused={v1_refused}" in run.stderr


def _shaped(slot: int, fill: int, last: bool = False) -> bytes:
    """One fuzz_gateway_v2_radio record: a well-formed UPLINK for the robot of ``slot``, one
    slot time (370 us) after the previous packet (earlier than its slot it would be refused)."""
    return bytes([(0x80 if last else 0) | 0x40 | 14, slot]) + bytes((fill + i) & 0xFF for i in range(30))


@pytest.mark.parametrize(("program", "relayed", "bad"), [
    (b"".join(_shaped(s, 16 * s, last=s == 3) for s in range(4)) * 3, 12, 0),  # 3 windows
    ((_shaped(0, 1) + _shaped(0, 2) + _shaped(1, 3, last=True)) * 3, 6, 3),  # a slot's second: counted
    ((bytes([5, 32]) + bytes(range(32))) * 4, 0, 4),                   # not an UPLINK: counted
], ids=["every_slot", "second_in_a_slot", "garbage"])
def test_the_v2_gateway_target_relays_verbatim_and_counts(tmp_path: Path, program: bytes,
                                                          relayed: int, bad: int) -> None:
    """The v2 relay target reaches the relay (TELEMETRY_V2 out) and the gateway's counting."""
    proc = make("fuzz")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    seed = tmp_path / "seed"
    seed.write_bytes(program)
    run = subprocess.run(
        [str(BUILD / "fuzz" / "fuzz_gateway_v2_radio"), str(seed)],
        capture_output=True, text=True, timeout=120, check=False,
        env={**os.environ, "DAFTC_FUZZ_REPORT": "1"},
    )
    assert run.returncode == 0, run.stderr[-2000:]
    assert f"relayed={relayed} bad={bad}" in run.stderr, run.stderr[-2000:]
