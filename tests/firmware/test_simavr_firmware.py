"""The real firmware images booting in simavr (tools/simavr_run.c, cycle-driven, deterministic).

No radio is attached (issue 7 owns the full firmware-in-the-loop harness), so these check what
needs no nRF24L01: the gateway's UART at 1 Mbaud, READY at boot and on HELLO, garbage tolerated;
the robot's motor pins driven low from .init3 on; the stack canary on both.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest
from fw_build import BUILD, make

import protocol
import protocol.messages
from protocol import Hello

RUNNER = BUILD / "host" / "simavr_run"
FREE_RAM = {"gateway": 2048 - 1400, "robot": 2048 - 1400}  # at least: static RAM is <= 1,400 B (RAM_LIMIT)


@pytest.fixture(scope="module")
def runner() -> Path:
    proc = make("all", "build/host/simavr_run")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return RUNNER


def heap_start(target: str) -> int:
    out = subprocess.run(["avr-nm", str(BUILD / f"{target}.elf")], capture_output=True, text=True,
                         check=True).stdout
    m = re.search(r"^0080([0-9a-f]{4}) B __heap_start$", out, re.MULTILINE)
    assert m is not None
    return int(m.group(1), 16)


def simulate(runner: Path, target: str, cycles: int, data: bytes, tmp: Path) -> tuple[dict[str, int], bytes]:
    (tmp / "in.bin").write_bytes(data)
    proc = subprocess.run(
        [str(runner), str(BUILD / f"{target}.elf"), str(cycles), hex(heap_start(target)),
         str(tmp / "in.bin"), str(tmp / "out.bin")],
        capture_output=True, text=True, timeout=300, check=False,
    )
    assert proc.returncode == 0, proc.stderr
    line = proc.stdout.strip().splitlines()[-1]
    report = {k: int(v, 0) for k, v in (kv.split("=") for kv in line.split())}
    return report, (tmp / "out.bin").read_bytes()


def test_gateway_boots_ready_and_answers_hello(runner: Path, tmp_path: Path) -> None:
    hello = protocol.encode_frame(Hello(protocol_version=protocol.PROTOCOL_VERSION,
                                        schema_hash=protocol.SCHEMA_HASH))
    garbage = bytes(range(1, 120)) + b"\x00" + b"\x05\x01\x02\x00"
    report, out = simulate(runner, "gateway", 12_000_000, garbage + hello + garbage + hello, tmp_path)
    assert report["ubrr"] == 1 and report["u2x"] == 1  # exactly 1 Mbaud at 16 MHz
    assert report["fed"] == 2 * (len(garbage) + len(hello))
    dec = protocol.FrameDecoder()
    msgs = dec.feed(out)
    readies = [m for m in msgs if m.NAME == "READY"]
    assert len(readies) == 3  # boot + two HELLOs, the garbage in between did no harm
    for r in readies:
        assert r.role == 1 and r.schema_hash == protocol.SCHEMA_HASH
        assert r.max_robots == protocol.messages.MAX_ROBOTS
        assert r.capabilities == 0  # no radio attached in this run
    assert {k: v for k, v in dec.counters.items() if k != "frames" and v} == {}
    assert 50 < report["stack_used"] < FREE_RAM["gateway"]


def test_robot_motor_pins_are_low_outputs_from_init3(runner: Path, tmp_path: Path) -> None:
    # 400 cycles after reset: .init3 has run, main() has not (the C runtime is still clearing .bss)
    early, _ = simulate(runner, "robot", 400, b"", tmp_path)
    assert early["ddrd"] & 0x60 == 0x60 and early["portd"] & 0x60 == 0  # PWM pins D5/D6
    assert early["ddrc"] & 0x0F == 0x0F and early["portc"] & 0x0F == 0  # IN1/IN2 pins A0..A3
    assert early["ddrb"] & 0x01 == 0x01 and early["portb"] & 0x01 == 0  # STBY (D8)
    # one second later, no command has arrived: still off, PWM compare at 0
    late, _ = simulate(runner, "robot", 16_000_000, b"", tmp_path)
    assert late["portd"] & 0x60 == 0 and late["portc"] & 0x0F == 0 and late["portb"] & 0x01 == 0
    assert late["ocr0a"] == 0 and late["ocr0b"] == 0
    assert late["portd"] & 0x9C == 0x9C  # encoder inputs pulled up
    assert 20 < late["stack_used"] < FREE_RAM["robot"]
