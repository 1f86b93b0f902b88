"""What authentication costs on the command-to-PWM path, on the real images in simavr (issue 15).

Runs the radio schedule v2 traffic of bench/fil.py (4 robots by default, ``--robots 16``: one
COMMAND_BATCH of up to 4 units per 4 robots each tick, the first flagged BATCH_FIRST) twice
in the same run: LEGACY (robots without a key: the null seam, zero tags) and KEYED (each robot's
EEPROM holds a key, written as ``daftc keys eeprom`` writes it; the host seals every unit with
host/link/secure.py's UnitAuth), and reports per mode the command-to-PWM latency (from the batch
frame's last byte at the gateway to the robot's PWM change, ms: median and p99), how many
commands reached the PWM, and how many UPLINKs the gateway relayed (one slot per robot a
tick).  ``keyed - legacy`` is what the robot's AES-CMAC verify adds.

The harness samples the PWM pins at the end of each lockstep chunk (``--chunk-us``, 100 µs as in
bench/fil.py): a PWM change is dated by the first chunk end after it, so the figures are
rounded UP to the chunk grid (up to +0.1 ms at 100 µs; ``--chunk-us 10`` shows the finer
structure at ~3x the CPU time).

``--robot-elf`` / ``--gateway-elf`` measure other images (an A/B against another checkout's
build, in the same run); the images must speak the same v2 unit layout.  Like every bench it also
times the fixed reference workload (bench/fil.py's) so runs on a loaded machine compare.

    python bench/auth_fil.py [--seconds 1.0] [--robots 4] [--chunk-us 100]
                             [--robot-elf PATH --gateway-elf PATH] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import protocol
from bench.fil import BYTE_CYCLES, _p99
from bench.reference import reference_workload
from host.keys import eeprom_image
from host.link.auth import RobotKey
from host.link.secure import UnitAuth
from protocol import radio_v2
from protocol.framing import build_frame
from protocol.messages import TelemetryV2
from sim_robot import fil

ROBOTS = 4


def _keys(robots: int = ROBOTS) -> dict[int, RobotKey]:
    return {r: RobotKey(r, bytes((17 * r + i) & 0xFF for i in range(16))) for r in range(robots)}


def traffic(seconds: float, auth: UnitAuth | None,
            robots: int = ROBOTS) -> tuple[fil.Script, list[tuple[int, protocol.Command]]]:
    """bench/fil.py's v2 traffic (the same duties), each unit sealed by ``auth`` (None: ctr_lo =
    the seq and a zero tag, the null seam's), 4 units a COMMAND_BATCH (unused cells: robot 0xFF,
    zeros).  ``sent``: (cycle of its batch's last byte, command)."""
    ids = list(range(robots))
    s = fil.session(ids)
    sent: list[tuple[int, protocol.Command]] = []
    empty = bytes([radio_v2.NO_ROBOT]) + bytes(radio_v2.UNIT_SIZE - 1)
    for k in range(max(int(seconds * 100) - 4, 0)):
        at = fil.ms(40 + 10 * k)
        burst = b""
        for b in range(0, robots, radio_v2.BATCH_UNITS):
            units = b""
            cmds = []
            for r in ids[b:b + radio_v2.BATCH_UNITS]:
                c = fil.command(r, k + 1, 30 + (k % 100), -(30 + (k % 50)))
                covered = radio_v2.CommandUnit(r, c.duty_left, c.duty_right, c.flags, c.expiry_ms,
                                               0).encode()[:radio_v2.UNIT_BODY]
                units += auth.seal_command(covered) if auth is not None else (
                    covered + c.seq.to_bytes(2, "little") + bytes(4))
                cmds.append(c)
            units += empty * (radio_v2.BATCH_UNITS - len(cmds))
            burst += build_frame(protocol.PROTOCOL_VERSION, radio_v2.MSG_COMMAND_BATCH,
                                 bytes([radio_v2.BATCH_FIRST if b == 0 else 0]) + units)
            sent += [(at + BYTE_CYCLES * len(burst), c) for c in cmds]
        s.raw(at, burst)
    return s, sent


def keyed_harness(robots: int, tmp: Path) -> tuple[UnitAuth, list[str]]:
    """The host's UnitAuth for robots 0..robots-1 and the harness arguments that load each robot's
    key into its EEPROM (the images written under ``tmp``)."""
    keys = _keys(robots)
    extra: list[str] = []
    for r, k in keys.items():
        image = tmp / f"r{r}.eeprom"
        image.write_bytes(eeprom_image(r, k))
        extra += ["--eeprom", f"{r}:{image}"]
    return UnitAuth(keys, list(range(robots))), extra


def measure(seconds: float, keyed: bool, tmp: Path, robots: int = ROBOTS,
            chunk_us: float = 100.0) -> dict[str, float | int | None]:
    auth, extra = keyed_harness(robots, tmp) if keyed else (None, [])
    script, sent = traffic(seconds, auth, robots)
    log = fil.run(script, robots=robots, until_ms=seconds * 1000 + 50, threads=2, extra=tuple(extra),
                  chunk_us=chunk_us)
    pwm = {r: log.pwm(r) for r in range(robots)}
    to_pwm: list[float] = []
    for end_cycle, c in sent:
        applied = [cy for cy, left, right in pwm[c.robot]
                   if (left, right) == (c.duty_left, c.duty_right) and cy >= end_cycle]
        if applied:
            to_pwm.append((applied[0] - end_cycle) / fil.CYCLES_PER_MS)
    return {
        "commands": len(sent),
        "applied": len(to_pwm),
        # the UPLINKs the gateway relayed (one slot per robot per tick): a robot whose slot
        # timing is off shows here, not in the latency
        "uplinks": len(log.messages(TelemetryV2)),
        "command_to_pwm_median_ms": statistics.median(to_pwm) if to_pwm else None,
        "command_to_pwm_p99_ms": _p99(to_pwm),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=1.0, help="simulated seconds per mode")
    ap.add_argument("--robots", type=int, default=ROBOTS, help="team size (1..16)")
    ap.add_argument("--chunk-us", type=float, default=100.0,
                    help="the harness's lockstep chunk (the PWM sampling grid), us")
    ap.add_argument("--robot-elf", type=Path, default=None, help="another robot image")
    ap.add_argument("--gateway-elf", type=Path, default=None, help="another gateway image")
    ap.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    a = ap.parse_args()
    if a.robot_elf is not None:
        fil.ROBOT_ELF = a.robot_elf
    if a.gateway_elf is not None:
        fil.GATEWAY_ELF = a.gateway_elf
    fil.check_built()
    load0 = os.getloadavg()
    ref_before = reference_workload(repeats=3)
    with tempfile.TemporaryDirectory() as d:
        modes = {name: measure(a.seconds, name == "keyed", Path(d), a.robots, a.chunk_us)
                 for name in ("legacy", "keyed")}
    ref_after = reference_workload(repeats=3)
    out = {
        "robots": a.robots, "seconds": a.seconds, "chunk_us": a.chunk_us, "robot_elf": str(fil.ROBOT_ELF),
        "gateway_elf": str(fil.GATEWAY_ELF), "modes": modes,
        "reference_ms": [ref_before["reference_ms"], ref_after["reference_ms"]],
        "load": [load0[0], os.getloadavg()[0]],
    }
    leg = modes["legacy"]["command_to_pwm_median_ms"]
    key = modes["keyed"]["command_to_pwm_median_ms"]
    if leg is not None and key is not None:
        out["auth_adds_median_ms"] = float(key) - float(leg)
    if a.json:
        sys.stdout.write(json.dumps(out) + "\n")
        return 0
    lines = [f"{a.robots} robots, {a.seconds:g} s per mode, PWM sampled every {a.chunk_us:g} us",
             "mode     applied/sent  cmd->PWM median  p99 (ms)  uplinks relayed"]
    for name, m in modes.items():
        med, p99 = m["command_to_pwm_median_ms"], m["command_to_pwm_p99_ms"]
        lines.append(f"{name:<8} {m['applied']:>5}/{m['commands']:<6}  "
                     f"{'-' if med is None else f'{med:.3f}':>15}  {'-' if p99 is None else f'{p99:.3f}':>8}"
                     f"  {m['uplinks']:>6}/{m['commands']}")
    if "auth_adds_median_ms" in out:
        lines.append(f"authentication adds {out['auth_adds_median_ms']:.3f} ms (median)")
    lines.append(f"reference workload {ref_before['reference_ms']:.0f} / {ref_after['reference_ms']:.0f} ms, "
                 f"load {load0[0]:.1f} -> {os.getloadavg()[0]:.1f}")
    sys.stdout.write("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
