"""Firmware in the loop: drive firmware/simavr/build/fil_harness from Python.

The harness (firmware/simavr/src/harness.c) runs the exact ``firmware/build/gateway.elf`` and N
copies of ``robot.elf`` (robot i has EEPROM byte 0 = i) in simavr, in lockstep at 16 MHz.  This
module is its deterministic, scripted side:

* :class:`Script` collects input at cycle numbers (16 000 cycles per simulated millisecond):
  frames for the gateway's UART, radio loss per robot, a stuck SPI bus (a hung robot loop),
  encoder edge rates; :meth:`Script.text` is the harness's script file format.
* :func:`run` runs the harness on a script and returns a :class:`FilLog`, the parsed event
  log (gateway output, PWM changes, resets, radio events, the baud registers).

Errors (module-local, documented here as protocol/errors.py asks)::

    DaftcError
    └── SimRobotError
        └── FilError        the harness is missing, fails, or writes a log this module cannot read
"""

from __future__ import annotations

import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import protocol
from sim_robot.errors import SimRobotError

ROOT = Path(__file__).resolve().parent.parent
HARNESS = ROOT / "firmware" / "simavr" / "build" / "fil_harness"
GATEWAY_ELF = ROOT / "firmware" / "build" / "gateway.elf"
ROBOT_ELF = ROOT / "firmware" / "build" / "robot.elf"
F_CPU = 16_000_000
CYCLES_PER_MS = F_CPU // 1000


class FilError(SimRobotError):
    """The harness is missing or failed, or its event log is malformed."""


def ms(t_ms: float) -> int:
    """Simulated milliseconds -> cycles."""
    return round(t_ms * CYCLES_PER_MS)


@dataclass
class Script:
    """Harness input, in cycle order (lines are sorted by cycle when written)."""

    lines: list[tuple[int, int, str]] = field(default_factory=list)

    def _add(self, cycle: int, text: str) -> None:
        if cycle < 0:
            raise FilError(f"script: negative cycle {cycle}")
        self.lines.append((cycle, len(self.lines), text))

    def raw(self, cycle: int, data: bytes) -> None:
        """Bytes for the gateway's UART, arriving from ``cycle`` on at the line rate."""
        if data:
            self._add(cycle, data.hex())

    def send(self, cycle: int, msg: protocol.Message) -> None:
        """One framed message for the gateway."""
        self.raw(cycle, protocol.encode_frame(msg))

    def loss(self, cycle: int, robot: int, down_pct: int, up_pct: int) -> None:
        """From ``cycle``: lose this share of packets to the robot and of its ACKs."""
        self._add(cycle, f"loss {robot} {down_pct} {up_pct}")

    def spi_hang(self, cycle: int, robot: int) -> None:
        """From ``cycle`` no SPI byte of this robot completes: its main loop hangs."""
        self._add(cycle, f"spi_hang {robot}")

    def encoders(self, cycle: int, robot: int, left_cps: float, right_cps: float) -> None:
        """Encoder edge rates (counts per second, signed) from ``cycle`` on."""
        self._add(cycle, f"enc {robot} {left_cps:.6f} {right_cps:.6f}")

    def end(self, cycle: int) -> None:
        self._add(cycle, "end")

    def text(self) -> str:
        return "".join(f"{c} {t}\n" for c, _, t in sorted(self.lines))


@dataclass(frozen=True)
class Event:
    cycle: int
    kind: str
    args: tuple[str, ...]


@dataclass
class FilLog:
    """The harness's event log, parsed."""

    events: list[Event]

    def of(self, kind: str) -> list[Event]:
        return [e for e in self.events if e.kind == kind]

    def gateway_frames(self) -> tuple[list[tuple[int, protocol.Message]], dict[str, int]]:
        """Decoded gateway output: (cycle of the chunk that completed the frame, message), and
        the host decoder's counters (all zero but ``frames`` for a clean stream)."""
        dec = protocol.FrameDecoder()
        out: list[tuple[int, protocol.Message]] = []
        for e in self.of("uart_tx"):
            for m in dec.feed(bytes.fromhex(e.args[0])):
                out.append((e.cycle, m))
        return out, dict(dec.counters)

    def messages(self, cls: type) -> list[tuple[int, protocol.Message]]:
        return [(c, m) for c, m in self.gateway_frames()[0] if isinstance(m, cls)]

    def pwm(self, robot: int) -> list[tuple[int, int, int]]:
        """(cycle, left, right) each time the robot's applied duty changed (-255..255)."""
        return [(e.cycle, int(e.args[1]), int(e.args[2])) for e in self.of("pwm") if int(e.args[0]) == robot]

    def resets(self, mcu: str) -> list[tuple[int, int]]:
        """(cycle, MCUSR) of each reset of "gw" or "r<i>" after power-on."""
        return [(e.cycle, int(e.args[1])) for e in self.of("reset") if e.args[0] == mcu]

    def baud(self) -> tuple[int, int, int]:
        """(UBRR0, U2X0, baud) as the gateway finally configured them."""
        b = self.of("baud")
        if not b:
            raise FilError("the gateway never enabled its USART")
        ubrr, u2x, baud = b[-1].args[1:]
        return int(ubrr), int(u2x), int(baud)

    def overruns(self) -> int:
        return len(self.of("overrun"))

    def end(self) -> dict[str, float]:
        e = self.of("end")
        if not e:
            raise FilError("the harness log has no end line")
        out: dict[str, float] = {"cycle": float(e[-1].cycle)}
        for kv in e[-1].args:
            k, v = kv.split("=")
            out[k] = float(v)
        return out


def parse_log(text: str) -> FilLog:
    events: list[Event] = []
    for n, line in enumerate(text.splitlines(), 1):
        parts = line.split()
        if not parts:
            continue
        try:
            cycle = int(parts[0])
        except ValueError as exc:
            raise FilError(f"harness log line {n}: no cycle number: {line!r}") from exc
        if len(parts) < 2:
            raise FilError(f"harness log line {n}: no event kind: {line!r}")
        events.append(Event(cycle, parts[1], tuple(parts[2:])))
    return FilLog(events)


def harness_command(
    robots: int,
    until_ms: float | None = None,
    *,
    seed: int = 1,
    chunk_us: float = 100.0,
    extra: tuple[str, ...] = (),
) -> list[str]:
    cmd = [
        str(HARNESS),
        "--gateway",
        str(GATEWAY_ELF),
        "--robot",
        str(ROBOT_ELF),
        "--robots",
        str(robots),
        "--seed",
        str(seed),
        "--chunk-us",
        f"{chunk_us:g}",
    ]
    if until_ms is not None:
        cmd += ["--until-ms", f"{until_ms:g}"]
    return cmd + list(extra)


def check_built() -> None:
    for p in (HARNESS, GATEWAY_ELF, ROBOT_ELF):
        if not p.exists():
            raise FilError(f"{p} is missing: run `make -C firmware` and `make -C firmware/simavr`")


def run(
    script: Script,
    robots: int,
    until_ms: float,
    *,
    seed: int = 1,
    chunk_us: float = 100.0,
    timeout_s: float = 600.0,
) -> FilLog:
    """Runs the harness on ``script`` for ``until_ms`` simulated milliseconds."""
    check_built()
    with tempfile.TemporaryDirectory(prefix="daftc_fil_") as tmp:
        sp = Path(tmp) / "script.txt"
        lp = Path(tmp) / "events.log"
        sp.write_text(script.text())
        cmd = harness_command(
            robots, until_ms, seed=seed, chunk_us=chunk_us, extra=("--script", str(sp), "--log", str(lp))
        )
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, check=False)
        if proc.returncode != 0:
            raise FilError(f"fil_harness exited with {proc.returncode}: {proc.stderr.strip()}")
        return parse_log(lp.read_text())
