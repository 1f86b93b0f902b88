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
from sim_robot import fil
from sim_robot.fil import command, session

TEAMS = (0, 1, 2, 4)
THREADS = (1, 2)
BYTE_CYCLES = 176  # simavr's 11-bit frame at 1 Mbaud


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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=3.0, help="simulated seconds per run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    a = ap.parse_args()
    fil.check_built()
    load0 = os.getloadavg()
    runs: dict[str, list[float]] = {}
    ratios: dict[str, list[float]] = {}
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
    out = {
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "loadavg_start": load0,
            "loadavg_end": os.getloadavg(),
        },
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
    }
    best4 = max(out["speed"][f"gateway+4/threads={th}"]["median"] for th in THREADS)
    out["target_realtime_with_4"] = {"best_median": best4, "met": best4 >= 1.0}
    if a.json:
        sys.stdout.write(json.dumps(out, indent=1) + "\n")
        return 0
    w = sys.stdout.write
    w(
        f"fil_harness, {a.seconds:g} simulated s per run, median of {a.repeats} "
        f"(cpus {os.cpu_count()}, load {load0[0]:.2f} -> {out['machine']['loadavg_end'][0]:.2f})\n"
    )
    w(f"{'configuration':28s} {'sim/wall':>9s} {'min':>7s} {'max':>7s} {'vs gateway':>11s}\n")
    for k, v in out["speed"].items():
        w(f"{k:28s} {v['median']:9.2f} {v['min']:7.2f} {v['max']:7.2f} {v['ratio_to_baseline']:11.2f}\n")
    w(f"real time with 4 robots: {'yes' if best4 >= 1.0 else 'NO'} (best median {best4:.2f})\n")
    w(f"latency, simulated ms, 4 robots, {out['commands']} commands:\n")
    for k, s in out["latency_ms"].items():
        if s["n"]:
            w(
                f"  {k:16s} median {s['median']:6.2f}  p99 {s['p99']:6.2f}  min {s['min']:6.2f}  "
                f"max {s['max']:6.2f}  (n={s['n']})\n"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
