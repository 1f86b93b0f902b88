"""Benchmark of firmware in the loop: the exact gateway.elf and robot.elf in simavr.

    .venv/bin/python bench/fil.py [--seconds 3] [--repeats 3] [--json]

Speed (``speed``): simulated seconds per wall second of fil_harness for the gateway alone (the
baseline) and the gateway plus 1, 2 and 4 robots, with the robots on 1 and on 2 threads, under
full traffic: the host's session (HELLO, CONFIG) then one COMMAND per robot every 10 ms, fed
to the gateway's UART at cycle numbers.  The wall time is the harness's own (its main loop,
without process start and ELF loading).  ``ratio_to_baseline`` = speed / the gateway-alone
speed of the same repeat.  Target (issue 7): >= 1.0 (real time) with 4 robots on 2 cores.

Latencies (``latency``), in simulated milliseconds, from the same kind of run with 4 robots:
  ``command_to_pwm``  the last byte of a COMMAND frame entering the gateway's UART -> the
                      addressed robot's OCR0x/direction pins showing the new duty (100 us
                      chunk resolution);
  ``round_trip``      the same start -> the gateway's TELEMETRY frame for that robot carrying
                      last_command_seq = this command's seq leaving the UART (host->robot->host).
Figures are medians of ``--repeats`` runs (min and max too); the machine's load is printed,
because other processes slow the emulation down.

Radio schedule (``schedule``, issue 14), one run per team size n in ``--schedule-sizes``
(default 4, 8, 12, 16) of ``--schedule-seconds`` simulated seconds of the same 100 Hz traffic;
host tick k is the moment its COMMAND burst starts (40 + 10 k ms), the first
``SCHEDULE_WARMUP_TICKS`` ticks (session set-up, READY) and the last one are not counted:
  ``served_fraction``         share of (robot, tick) pairs in which the tick's command reached
                              the robot's PWM before the next tick's burst started AND a
                              TELEMETRY of that robot left the gateway within the tick;
  ``command_to_pwm_p99_ms``   p99 over the commands that reached the PWM at all (command_to_pwm
                              as above); commands never applied are in served_fraction;
  ``telemetry_age_p99_ms``    at each host tick, for each robot, now - the sample time of the
                              newest TELEMETRY the host has received from it (TELEMETRY.timestamp_ms
                              is the robot's millis() of the sample; every MCU starts at cycle 0,
                              so it is common time to about 1 ms); a robot with no TELEMETRY yet
                              counts as the time since the first counted tick's start.
  ``ticks``, ``commands``, ``command_to_pwm_median_ms``, ``telemetry_age_median_ms`` as well;
  ``stack_unused_gateway`` / ``stack_unused_robot_min``: the stack canary at the run's end (free
  RAM above the static data the stack never reached, boot.cpp paints it); ``stack_headroom`` in
  the output is the minimum over the schedule runs against the 400-byte target.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


import protocol
from bench.reference import reference_workload
from protocol import radio_v2
from protocol.messages import CommandBatch, TelemetryV2
from sim_robot import fil
from sim_robot.fil import command, session

TEAMS = (0, 1, 2, 4)
SCHEDULE_SIZES = (4, 8, 12, 16)
SCHEDULE_WARMUP_TICKS = 5
HARNESS_MAX_ROBOTS = 16  # firmware/simavr/src/harness.c MAX_ROBOTS
THREADS = (1, 2)
BYTE_CYCLES = 176  # simavr's 11-bit frame at 1 Mbaud
STACK_HEADROOM_TARGET = 400  # bytes of free RAM the stack never reached (issue 14)
#: the gateway image over RF24 (``make -C firmware gateway_rf24``), for ``--rf24``
RF24_GATEWAY_ELF = fil.GATEWAY_ELF.with_name("gateway_rf24.elf")


def traffic(robots: int, seconds: float) -> tuple[fil.Script, list[tuple[int, protocol.Command]]]:
    ids = list(range(robots))
    s = session(ids) if robots else session([0])
    sent: list[tuple[int, protocol.Command]] = []
    n_ticks = int(seconds * 100) - 4
    for k in range(max(n_ticks, 0)):
        at = fil.ms(40 + 10 * k)
        burst = b""
        for r in ids:
            c = command(r, k + 1, 30 + (k % 100), -(30 + (k % 50)))
            burst += protocol.encode_frame(c)
            sent.append((at + BYTE_CYCLES * len(burst), c))
        if burst:
            s.raw(at, burst)
    return s, sent


def traffic_v2(robots: int, seconds: float) -> tuple[fil.Script, list[tuple[int, protocol.Command]]]:
    """The same commands as :func:`traffic`, as radio-schedule-v2 COMMAND_BATCH frames (4 units
    each, ctr_lo = the seq, a zero tag: the firmware's null auth seam).  ``sent`` names each
    command with the cycle its batch frame's last byte arrives."""
    ids = list(range(robots))
    s = session(ids) if robots else session([0])
    sent: list[tuple[int, protocol.Command]] = []
    n_ticks = int(seconds * 100) - 4
    for k in range(max(n_ticks, 0)):
        at = fil.ms(40 + 10 * k)
        burst = b""
        for b in range(0, robots, radio_v2.BATCH_UNITS):
            fields: dict[str, int | bytes] = {"batch_flags": radio_v2.BATCH_FIRST if b == 0 else 0}
            cmds = []
            for j in range(radio_v2.BATCH_UNITS):
                r = b + j
                c = command(r, k + 1, 30 + (k % 100), -(30 + (k % 50))) if r < robots else None
                fields.update(
                    {
                        f"robot{j}": c.robot if c else radio_v2.NO_ROBOT,
                        f"duty_left{j}": c.duty_left if c else 0,
                        f"duty_right{j}": c.duty_right if c else 0,
                        f"flags{j}": c.flags if c else 0,
                        f"expiry_ms{j}": c.expiry_ms if c else 0,
                        f"ctr_lo{j}": c.seq if c else 0,
                        f"tag{j}": b"\x00" * 4,
                    }
                )
                if c:
                    cmds.append(c)
            burst += protocol.encode_frame(CommandBatch(**fields))  # type: ignore[arg-type]
            sent += [(at + BYTE_CYCLES * len(burst), c) for c in cmds]
        if burst:
            s.raw(at, burst)
    return s, sent


def speed(robots: int, threads: int, seconds: float) -> float:
    script, _ = traffic(robots, seconds)
    log = fil.run(script, robots=robots, until_ms=seconds * 1000, threads=threads)
    end = log.end()
    return seconds / end["wall_s"]


def latencies(seconds: float, robots: int = 4) -> dict[str, list[float]]:
    script, sent = traffic(robots, seconds)
    log = fil.run(script, robots=robots, until_ms=seconds * 1000 + 50, threads=2)
    pwm = {r: log.pwm(r) for r in range(robots)}
    tel = [(c, m) for c, m in log.messages(protocol.Telemetry)]
    to_pwm: list[float] = []
    rtt: list[float] = []
    for end_cycle, c in sent:
        applied = [cy for cy, left, right in pwm[c.robot] if (left, right) == (c.duty_left, c.duty_right)]
        applied = [cy for cy in applied if cy >= end_cycle]
        if applied:
            to_pwm.append((applied[0] - end_cycle) / fil.CYCLES_PER_MS)
        back = [cy for cy, m in tel if m.robot == c.robot and m.last_command_seq == c.seq and cy >= end_cycle]
        if back:
            rtt.append((back[0] - end_cycle) / fil.CYCLES_PER_MS)
    return {"command_to_pwm": to_pwm, "round_trip": rtt, "sent": [float(len(sent))]}


def _p99(xs: list[float]) -> float | None:
    if not xs:
        return None
    s = sorted(xs)
    return s[min(len(s) - 1, int(0.99 * len(s)))]


def schedule(
    robots: int,
    seconds: float,
    seed: int = 1,
    losses: tuple[tuple[int, int, int], ...] = (),
    v2: bool = False,
) -> dict[str, object]:
    """The radio schedule's figures for a team of ``robots`` (see the module docstring).

    ``losses``: (robot index, down %, up %) radio loss from the start (a dead robot: 100, 100);
    ``served_by_robot`` (list, one fraction per robot) shows who paid for it.  ``v2``: the host
    sends COMMAND_BATCH frames and the TELEMETRY it reads is TELEMETRY_V2 (radio schedule v2).
    """
    script, sent = traffic_v2(robots, seconds) if v2 else traffic(robots, seconds)
    for r, down, up in losses:
        script.loss(0, r, down, up)
    n_ticks = int(seconds * 100) - 4
    log = fil.run(script, robots=robots, until_ms=seconds * 1000 + 50, seed=seed, threads=2)
    tick_start = [fil.ms(40 + 10 * k) for k in range(n_ticks + 1)]
    pwm = {r: log.pwm(r) for r in range(robots)}
    tel: dict[int, list[tuple[int, protocol.Telemetry]]] = {r: [] for r in range(robots)}
    for cy, m in log.messages(TelemetryV2 if v2 else protocol.Telemetry):
        if m.robot in tel:
            tel[m.robot].append((cy, m))  # type: ignore[arg-type]
    counted = range(SCHEDULE_WARMUP_TICKS, n_ticks - 1)
    served = 0
    pairs = 0
    by_robot = [0] * robots
    to_pwm: list[float] = []
    for i, (end_cycle, c) in enumerate(sent):
        k = i // robots
        if k not in counted:
            continue
        pairs += 1
        nxt = tick_start[k + 1]
        applied = [cy for cy, left, right in pwm[c.robot] if (left, right) == (c.duty_left, c.duty_right)]
        applied = [cy for cy in applied if cy >= end_cycle]
        if applied:
            to_pwm.append((applied[0] - end_cycle) / fil.CYCLES_PER_MS)
        in_tick = any(tick_start[k] <= cy < nxt for cy, _ in tel[c.robot])
        if applied and applied[0] < nxt and in_tick:
            served += 1
            by_robot[c.robot] += 1
    ages: list[float] = []
    first = tick_start[counted.start]
    for r in range(robots):
        msgs = tel[r]
        j = 0
        newest: int | None = None
        for k in counted:
            now = tick_start[k]
            while j < len(msgs) and msgs[j][0] < now:
                newest = msgs[j][1].timestamp_ms
                j += 1
            now_ms = now / fil.CYCLES_PER_MS
            if newest is None:
                ages.append(now_ms - first / fil.CYCLES_PER_MS)
            else:
                ages.append(float((int(now_ms) - newest) % 65536) + now_ms % 1.0)
    stack = stack_unused(log)
    return {
        "stack_unused_gateway": stack.get("gw"),
        "stack_unused_robot_min": min((v for k, v in stack.items() if k != "gw"), default=None),
        "served_fraction": served / pairs if pairs else 0.0,
        "command_to_pwm_p99_ms": _p99(to_pwm),
        "command_to_pwm_median_ms": statistics.median(to_pwm) if to_pwm else None,
        "telemetry_age_p99_ms": _p99(ages),
        "telemetry_age_median_ms": statistics.median(ages) if ages else None,
        "served_by_robot": [b / len(counted) if len(counted) else 0.0 for b in by_robot],
        "ticks": len(counted),
        "commands": pairs,
    }


def stack_unused(log: fil.FilLog) -> dict[str, int]:
    """The harness's stack canary at the end of a run: {mcu ("gw", "r0", ...): bytes of free
    RAM above the static data that the stack never reached} (boot.cpp paints them 0xA5)."""
    out: dict[str, int] = {}
    for e in log.of("stack"):
        out[e.args[0]] = int(e.args[1].split("=")[1])
    return out


def summary(xs: list[float]) -> dict[str, float]:
    if not xs:
        return {"n": 0}
    s = sorted(xs)
    return {
        "n": len(s),
        "median": statistics.median(s),
        "p99": s[min(len(s) - 1, int(0.99 * len(s)))],
        "min": s[0],
        "max": s[-1],
    }


def _sizes(text: str) -> list[int]:
    out = [int(x) for x in text.split(",") if x.strip()]
    for n in out:
        if not 1 <= n <= HARNESS_MAX_ROBOTS:
            raise SystemExit(f"--schedule-sizes: {n} is not 1..{HARNESS_MAX_ROBOTS}")
    return out


def _fmt(v: float | int | None, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=3.0, help="simulated seconds per run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    ap.add_argument("--schedule-seconds", type=float, default=1.0, help="simulated seconds per schedule run")
    ap.add_argument(
        "--schedule-sizes",
        default=",".join(str(n) for n in SCHEDULE_SIZES),
        help="team sizes of the schedule runs (comma separated; empty: none)",
    )
    ap.add_argument("--only-schedule", action="store_true", help="skip the speed and latency runs")
    ap.add_argument(
        "--v2",
        action="store_true",
        help="radio schedule v2: the host sends COMMAND_BATCH frames (firmware/README.md)",
    )
    ap.add_argument(
        "--degradation",
        action="store_true",
        help="also run the largest team with robot 0 dead, then with 20 %% loss on robot 0",
    )
    ap.add_argument(
        "--rf24",
        action="store_true",
        help="run firmware/build/gateway_rf24.elf (the gateway over RF24, the reference the lean "
        "nRF24 driver is measured against) instead of gateway.elf",
    )
    a = ap.parse_args()
    sizes = _sizes(a.schedule_sizes)
    if a.rf24:
        fil.GATEWAY_ELF = RF24_GATEWAY_ELF
    fil.check_built()
    load0 = os.getloadavg()
    ref_before = reference_workload(repeats=3)
    runs: dict[str, list[float]] = {}
    ratios: dict[str, list[float]] = {}
    lat: dict[str, list[float]] = {"sent": [0.0]}
    if not a.only_schedule:
        for _ in range(a.repeats):  # interleaved, so a load burst hits every configuration alike
            base = speed(0, 1, a.seconds)
            runs.setdefault("gateway", []).append(base)
            for n in TEAMS[1:]:
                for th in THREADS:
                    key = f"gateway+{n}/threads={th}"
                    v = speed(n, th, a.seconds)
                    runs.setdefault(key, []).append(v)
                    ratios.setdefault(key, []).append(v / base)
        lat = latencies(a.seconds)
    sched = {str(n): schedule(n, a.schedule_seconds, v2=a.v2) for n in sizes}
    degradation: dict[str, object] = {}
    if a.degradation:
        n = max(sizes) if sizes else 4
        degradation[f"{n}_robot0_dead"] = schedule(n, a.schedule_seconds, losses=((0, 100, 100),), v2=a.v2)
        degradation[f"{n}_robot0_20pct_loss"] = schedule(
            n, a.schedule_seconds, losses=((0, 20, 20),), v2=a.v2
        )
    ref_after = reference_workload(repeats=3)
    out: dict[str, object] = {
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "loadavg_start": load0,
            "loadavg_end": os.getloadavg(),
        },
        "reference": {"before": ref_before, "after": ref_after},
        "seconds": a.seconds,
        "repeats": a.repeats,
        "speed": {
            k: {
                "median": statistics.median(v),
                "min": min(v),
                "max": max(v),
                "ratio_to_baseline": statistics.median(ratios[k]) if k in ratios else 1.0,
            }
            for k, v in runs.items()
        },
        "latency_ms": {k: summary(v) for k, v in lat.items() if k != "sent"},
        "commands": int(lat["sent"][0]),
        "schedule_seconds": a.schedule_seconds,
        "schedule_version": 2 if a.v2 else 1,
        "gateway_elf": fil.GATEWAY_ELF.name,
        "schedule": sched,
        "degradation": degradation,
    }
    if runs:
        best4 = max(runs_median(runs, f"gateway+4/threads={th}") for th in THREADS)
        out["target_realtime_with_4"] = {"best_median": best4, "met": best4 >= 1.0}
    if "16" in sched:
        s16 = sched["16"]
        out["target_schedule_16"] = {
            "served_fraction": s16["served_fraction"] == 1.0,
            "command_to_pwm_p99_ms<=2.0": s16["command_to_pwm_p99_ms"] is not None
            and float(s16["command_to_pwm_p99_ms"]) <= 2.0,
            "telemetry_age_p99_ms<=12": s16["telemetry_age_p99_ms"] is not None
            and float(s16["telemetry_age_p99_ms"]) <= 12.0,
        }
    runs_all = list(sched.values()) + list(degradation.values())
    gw = [int(v["stack_unused_gateway"]) for v in runs_all if v.get("stack_unused_gateway") is not None]  # type: ignore[call-overload]
    rb = [int(v["stack_unused_robot_min"]) for v in runs_all if v.get("stack_unused_robot_min") is not None]  # type: ignore[call-overload]
    out["stack_headroom"] = {
        "gateway_min_bytes": min(gw) if gw else None,
        "robot_min_bytes": min(rb) if rb else None,
        "target_bytes": STACK_HEADROOM_TARGET,
        "met": bool(gw and rb) and min(gw + rb) >= STACK_HEADROOM_TARGET,
    }
    if a.json:
        sys.stdout.write(json.dumps(out, indent=1) + "\n")
        return 0
    w = sys.stdout.write
    w(
        f"fil_harness (cpus {os.cpu_count()}, load {load0[0]:.2f} -> {os.getloadavg()[0]:.2f}); reference "
        f"workload {ref_before['reference_ms']:.0f} ms before, {ref_after['reference_ms']:.0f} ms after\n"
    )
    if runs:
        w(f"speed, {a.seconds:g} simulated s per run, median of {a.repeats}\n")
        w(f"{'configuration':28s} {'sim/wall':>9s} {'min':>7s} {'max':>7s} {'vs gateway':>11s}\n")
        for k, v in out["speed"].items():  # type: ignore[union-attr]
            w(f"{k:28s} {v['median']:9.2f} {v['min']:7.2f} {v['max']:7.2f} {v['ratio_to_baseline']:11.2f}\n")
        best = out["target_realtime_with_4"]["best_median"]  # type: ignore[index]
        w(f"real time with 4 robots: {'yes' if best >= 1.0 else 'NO'} (best median {best:.2f})\n")
        w(f"latency, simulated ms, 4 robots, {out['commands']} commands:\n")
        for k, sm in out["latency_ms"].items():  # type: ignore[union-attr]
            if sm["n"]:
                w(
                    f"  {k:16s} median {sm['median']:6.2f}  p99 {sm['p99']:6.2f}  min {sm['min']:6.2f}  "
                    f"max {sm['max']:6.2f}  (n={sm['n']})\n"
                )
    if sched:
        w(
            f"radio schedule, 100 Hz host ticks, {a.schedule_seconds:g} simulated s per team (targets at 16: "
            "served 1.0, command->PWM p99 <= 2.0 ms, telemetry age p99 <= 12 ms)\n"
        )
        w(
            f"{'robots':>6s} {'served':>7s} {'cmd->pwm p50':>13s} {'p99':>7s} "
            f"{'tel. age p50':>13s} {'p99':>7s} {'ticks':>6s}\n"
        )
        for n, v in sched.items():
            w(
                f"{n:>6s} {_fmt(v['served_fraction'], '7.3f')} "
                f"{_fmt(v['command_to_pwm_median_ms'], '13.2f')} "
                f"{_fmt(v['command_to_pwm_p99_ms'], '7.2f')} {_fmt(v['telemetry_age_median_ms'], '13.2f')} "
                f"{_fmt(v['telemetry_age_p99_ms'], '7.2f')} {v['ticks']:6d}\n"
            )
    for name, v in degradation.items():
        per = v["served_by_robot"]  # type: ignore[index]
        w(f"{name}: served by robot {' '.join(f'{x:.2f}' for x in per)}\n")
    sh: dict[str, object] = out["stack_headroom"]  # type: ignore[assignment]
    if sched:
        verdict = "met" if sh["met"] else "NOT met"
        w(
            f"stack headroom measured (canary, min over the schedule runs): gateway "
            f"{sh['gateway_min_bytes']} B, robot {sh['robot_min_bytes']} B "
            f"(target >= {STACK_HEADROOM_TARGET}: {verdict})\n"
        )
    return 0


def runs_median(runs: dict[str, list[float]], key: str) -> float:
    return statistics.median(runs[key])


if __name__ == "__main__":
    sys.exit(main())
