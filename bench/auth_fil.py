"""What authentication costs on the command-to-PWM path, on the real images in simavr (issue 15).

Runs the radio schedule v2 traffic of bench/fil.py (4 robots, one COMMAND_BATCH per tick) twice
in the same run: LEGACY (robots without a key: the null seam, zero tags) and KEYED (each robot's
EEPROM holds a key, written as ``daftc keys eeprom`` writes it; the host seals every unit with
host/link/secure.py's UnitAuth), and reports per mode the command-to-PWM latency (from the batch
frame's last byte at the gateway to the robot's PWM change, ms: median and p99) and how many
commands reached the PWM.  ``keyed - legacy`` is what the robot's AES-CMAC verify adds.

``--robot-elf`` / ``--gateway-elf`` measure other images (an A/B against another checkout's
build, in the same run); the images must speak the same v2 unit layout.  Like every bench it also
times the fixed reference workload (bench/fil.py's) so runs on a loaded machine compare.

    python bench/auth_fil.py [--seconds 1.0] [--robot-elf PATH --gateway-elf PATH] [--json]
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
from sim_robot import fil

ROBOTS = 4


def _keys() -> dict[int, RobotKey]:
    return {r: RobotKey(r, bytes((17 * r + i) & 0xFF for i in range(16))) for r in range(ROBOTS)}


def traffic(seconds: float, auth: UnitAuth | None) -> tuple[fil.Script, list[tuple[int, protocol.Command]]]:
    """bench/fil.py's v2 traffic (the same duties), each unit sealed by ``auth`` (None: ctr_lo =
    the seq and a zero tag, the null seam's).  ``sent``: (cycle of the batch's last byte, command)."""
    ids = list(range(ROBOTS))
    s = fil.session(ids)
    sent: list[tuple[int, protocol.Command]] = []
    for k in range(max(int(seconds * 100) - 4, 0)):
        at = fil.ms(40 + 10 * k)
        units = b""
        cmds = []
        for r in ids:
            c = fil.command(r, k + 1, 30 + (k % 100), -(30 + (k % 50)))
            covered = radio_v2.CommandUnit(r, c.duty_left, c.duty_right, c.flags, c.expiry_ms,
                                           0).encode()[:radio_v2.UNIT_BODY]
            units += auth.seal_command(covered) if auth is not None else (
                covered + c.seq.to_bytes(2, "little") + bytes(4))
            cmds.append(c)
        burst = build_frame(protocol.PROTOCOL_VERSION, radio_v2.MSG_COMMAND_BATCH,
                            bytes([radio_v2.BATCH_FIRST]) + units)
        s.raw(at, burst)
        sent += [(at + BYTE_CYCLES * len(burst), c) for c in cmds]
    return s, sent


def measure(seconds: float, keyed: bool, tmp: Path) -> dict[str, float | int | None]:
    extra: list[str] = []
    auth = None
    if keyed:
        keys = _keys()
        auth = UnitAuth(keys, list(range(ROBOTS)))
        for r, k in keys.items():
            image = tmp / f"r{r}.eeprom"
            image.write_bytes(eeprom_image(r, k))
            extra += ["--eeprom", f"{r}:{image}"]
    script, sent = traffic(seconds, auth)
    log = fil.run(script, robots=ROBOTS, until_ms=seconds * 1000 + 50, threads=2, extra=tuple(extra))
    pwm = {r: log.pwm(r) for r in range(ROBOTS)}
    to_pwm: list[float] = []
    for end_cycle, c in sent:
        applied = [cy for cy, left, right in pwm[c.robot]
                   if (left, right) == (c.duty_left, c.duty_right) and cy >= end_cycle]
        if applied:
            to_pwm.append((applied[0] - end_cycle) / fil.CYCLES_PER_MS)
    return {
        "commands": len(sent),
        "applied": len(to_pwm),
        "command_to_pwm_median_ms": statistics.median(to_pwm) if to_pwm else None,
        "command_to_pwm_p99_ms": _p99(to_pwm),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=1.0, help="simulated seconds per mode")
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
        modes = {name: measure(a.seconds, name == "keyed", Path(d)) for name in ("legacy", "keyed")}
    ref_after = reference_workload(repeats=3)
    out = {
        "robots": ROBOTS, "seconds": a.seconds, "robot_elf": str(fil.ROBOT_ELF),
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
    lines = ["mode     applied/sent  cmd->PWM median  p99 (ms)"]
    for name, m in modes.items():
        med, p99 = m["command_to_pwm_median_ms"], m["command_to_pwm_p99_ms"]
        lines.append(f"{name:<8} {m['applied']:>5}/{m['commands']:<6}  "
                     f"{'-' if med is None else f'{med:.3f}':>15}  {'-' if p99 is None else f'{p99:.3f}':>8}")
    if "auth_adds_median_ms" in out:
        lines.append(f"authentication adds {out['auth_adds_median_ms']:.3f} ms (median)")
    lines.append(f"reference workload {ref_before['reference_ms']:.0f} / {ref_after['reference_ms']:.0f} ms, "
                 f"load {load0[0]:.1f} -> {os.getloadavg()[0]:.1f}")
    sys.stdout.write("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
