"""Flash the gateway or a robot: build if needed, write with avrdude, set the robot id, verify.

The steps of ``daftc flash gateway|robot --port PORT [--id N]``, as commands (so ``--dry-run``
can print them and a test can run them against a fake avrdude):

1. ``make -C firmware TARGET`` builds ``firmware/build/TARGET.hex`` when a source changed
   (quick otherwise);
2. ``avrdude -p m328p -c arduino -P PORT -b BAUD -D -U flash:w:HEX:i`` writes it through the
   board's serial bootloader (avrdude reads the flash back after writing), and for a robot with
   an id ``-U eeprom:w:ID:m`` writes the id into EEPROM byte 0, where the robot firmware reads it
   at boot (firmware/src/hw/robot_main.cpp, ``robot_id_from_eeprom``: 0..31, else its built-in
   ``ROBOT_ID``);
3. a second avrdude run verifies both against the file and the id (``-U flash:v:...``,
   ``-U eeprom:v:...``): an old optiboot that ignores EEPROM writes is caught here.

EEPROM layout today: byte 0 is the robot id; nothing else is stored (a key will follow it).

avrdude's failures are named by their usual cause (:func:`diagnose`): a wrong or busy port, no
bootloader answering (not an Arduino bootloader, a board that does not reset, or an old
bootloader's 57600 baud), a wrong chip, a verification mismatch.
"""

from __future__ import annotations

import shlex
import shutil
import subprocess
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from host.errors import HostError

ROOT = Path(__file__).resolve().parent.parent
FIRMWARE = ROOT / "firmware"
TARGETS = ("gateway", "robot")
ROBOT_ID_MAX = 31  # the robot firmware accepts 0..31 from EEPROM byte 0
EEPROM_ID_ADDRESS = 0
DEFAULT_BAUD = 115200  # optiboot (Uno, newer Nano); the old Nano bootloader runs at 57600
PART = "m328p"
PROGRAMMER = "arduino"


class FlashError(HostError):
    """A flash step failed; the message names the step, the likely causes and avrdude's own words."""


@dataclass(frozen=True)
class Step:
    """One command of the flash and what it does."""

    what: str
    argv: tuple[str, ...]

    def shell(self) -> str:
        return shlex.join(self.argv)


@dataclass(frozen=True)
class FlashPlan:
    target: str
    port: str
    robot_id: int | None
    baud: int
    hex_path: Path
    steps: tuple[Step, ...]


def _avrdude(port: str, baud: int, *ops: str) -> tuple[str, ...]:
    args = ["avrdude", "-p", PART, "-c", PROGRAMMER, "-P", port, "-b", str(baud), "-D"]
    for op in ops:
        args += ["-U", op]
    return tuple(args)


def plan_flash(target: str, port: str, robot_id: int | None = None, baud: int = DEFAULT_BAUD,
               build: bool = True, firmware: Path = FIRMWARE) -> FlashPlan:
    """The commands that flash ``target`` on ``port``; raises :class:`FlashError` for bad input."""
    if target not in TARGETS:
        raise FlashError(f"unknown target {target!r}: flash gateway or robot")
    if not port:
        raise FlashError("--port is required: the board's serial port, e.g. /dev/ttyUSB0")
    if robot_id is not None:
        if target != "robot":
            raise FlashError("--id is for a robot: the gateway has no robot id")
        if not 0 <= robot_id <= ROBOT_ID_MAX:
            raise FlashError(
                f"--id {robot_id}: a robot id is 0..{ROBOT_ID_MAX} (the radio address's last byte)"
            )
    if not 300 <= baud <= 2_000_000:
        raise FlashError(f"--baud {baud}: not a bootloader baud rate (115200, or 57600 for an old Nano)")
    hex_path = firmware / "build" / f"{target}.hex"
    steps = []
    if build:
        steps.append(Step(f"build firmware/build/{target}.hex (quick when nothing changed)",
                          ("make", "-s", "-C", str(firmware), target)))
    writes = [f"flash:w:{hex_path}:i"]
    verifies = [f"flash:v:{hex_path}:i"]
    if robot_id is not None:
        writes.append(f"eeprom:w:{robot_id:#04x}:m")
        verifies.append(f"eeprom:v:{robot_id:#04x}:m")
    what = f"write {target}.hex"
    if robot_id is not None:
        what += f" and robot id {robot_id} (EEPROM byte 0)"
    steps.append(Step(what, _avrdude(port, baud, *writes)))
    steps.append(Step("verify " + ("the flash and the id" if robot_id is not None else "the flash"),
                      _avrdude(port, baud, *verifies)))
    return FlashPlan(target, port, robot_id, baud, hex_path, tuple(steps))


#: (what avrdude says, the usual cause), checked in order
_CAUSES: tuple[tuple[tuple[str, ...], str], ...] = (
    (("permission denied",),
     "no permission on the port: add yourself to the dialout group (sudo usermod -aG dialout $USER, "
     "then log in again)"),
    (("device or resource busy",),
     "the port is in use: stop whatever holds it (daftc run, a serial monitor, ModemManager)"),
    (("can't open device", "cannot open port", "no such file or directory", "ser_open()"),
     "wrong port: no such device; plug the board in and look for it with ls /dev/ttyUSB* /dev/ttyACM*"),
    (("expected signature", "device signature", "invalid device signature"),
     "not an ATmega328P answering (a different board or chip, or a bad connection)"),
    (("not in sync", "not responding", "getsync", "protocol error", "timeout communicating"),
     "no bootloader answered: the wrong port (another USB serial device), a board without the "
     "Arduino bootloader (burn one with an ISP programmer), a board that does not reset when the "
     "port opens (press reset just as avrdude starts), or an old bootloader's baud: an older Nano "
     "runs at 57600, try --baud 57600"),
    (("verification error", "content mismatch", "verification mismatch"),
     "what was read back differs from what was written: a flaky USB cable or adapter, or (for the "
     "EEPROM id) a bootloader that ignores EEPROM writes, as optiboot before version 6 does: "
     "update the bootloader, or build the id in (make -C firmware clean robot ROBOT_ID=N) and flash "
     "with --no-build"),
)


def diagnose(output: str) -> list[str]:
    """The likely causes of a failed avrdude run, from what it printed (none if nothing matched)."""
    low = output.lower()
    return [cause for needles, cause in _CAUSES if any(n in low for n in needles)]


def _tail(text: str, lines: int = 12) -> str:
    kept = [ln for ln in text.strip().splitlines() if ln.strip()][-lines:]
    return "\n".join(f"    {ln}" for ln in kept)


Runner = Callable[[Sequence[str]], subprocess.CompletedProcess[str]]


def _run(argv: Sequence[str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(list(argv), capture_output=True, text=True, check=False, timeout=600)


def execute(plan: FlashPlan, on_step: Callable[[Step], None] | None = None, run: Runner = _run) -> None:
    """Run the plan's steps in order; raise :class:`FlashError` at the first that fails."""
    for step in plan.steps:
        tool = step.argv[0]
        if shutil.which(tool) is None:
            fix = "sudo apt-get install avrdude" if tool == "avrdude" else "./run setup"
            raise FlashError(f"{step.what}: {tool} is not installed ({fix})")
        if on_step is not None:
            on_step(step)
        done = run(step.argv)
        if done.returncode == 0:
            if tool == "make" and not plan.hex_path.is_file():
                raise FlashError(f"{step.what}: make succeeded but {plan.hex_path} is missing")
            continue
        said = (done.stdout or "") + (done.stderr or "")
        if tool == "make":
            raise FlashError(f"{step.what} failed (exit {done.returncode}):\n{_tail(said, 30)}")
        causes = diagnose(said) or ["avrdude failed for a reason not recognised: read its output below"]
        listed = "\n".join(f"  - {c}" for c in causes)
        raise FlashError(
            f"{step.what} failed on {plan.port} (avrdude exit {done.returncode}); likely:\n{listed}\n"
            f"  avrdude said:\n{_tail(said)}"
        )
