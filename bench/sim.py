"""Benchmark of the emulator: simulated seconds per wall second, lockstep, 4 / 16 / 64 robots.

    .venv/bin/python bench/sim.py [--seconds 5] [--repeats 5] [--json]

What is timed (``emulator``): the whole gateway emulator in lockstep, driven by the
host's frames (the ``host`` tick policy): it decodes one COMMAND frame per robot per
10 ms tick, runs the radio model, the firmware rules, the physics (≤ 1 ms substeps, cut
at the radio arrival), the sensors, and encodes TELEMETRY, POSE and LINK_STATS frames.
The host's COMMAND frames are encoded before the clock starts and the output bytes are
read but not decoded: only the emulator's work is measured.  A gateway addresses at most
32 robots and a 10 ms tick carries about 17 exchanges, so 64 robots run as 4 gateways of
16 (4 radio channels), stepped one after the other in the same thread.

Baselines measured in the same run:
  ``physics_naive``  the physics alone with the naive step (``step_robot_reference``: M̄,
                     V̄ rebuilt, ``motor_torque`` and ``np.linalg.solve`` every substep),
                     the same 10 ms tick and ≤ 1 ms substeps, for the same robots.
  ``physics_fast``   the physics alone with the emulator's kernel (``step_robot``).
``ratio`` = emulator / physics_naive: how much faster the whole emulator runs than the
naive physics alone.  Figures are medians of ``--repeats`` runs; the machine's other load
shows in the spread (min/max are printed too).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import protocol
from sim_robot.faults import FaultSchedule
from sim_robot.gateway import Gateway
from sim_robot.physics import RobotParams, RobotState, step_robot, step_robot_reference
from sim_robot.world import RobotSpec

TICK = 0.01
TEAM_SIZES = (4, 16, 64)
ROBOTS_PER_GATEWAY = 16
TARGET_AT_4 = 100.0


def gateways_for(n: int) -> list[list[int]]:
    """Robot addresses per gateway for a team of n."""
    groups: list[list[int]] = []
    left = n
    while left > 0:
        k = min(ROBOTS_PER_GATEWAY, left)
        groups.append(list(range(1, k + 1)))
        left -= k
    return groups


def build(n: int, seconds: float, seed: int) -> tuple[list[Gateway], list[list[bytes]]]:
    gws: list[Gateway] = []
    streams: list[list[bytes]] = []
    ticks = round(seconds / TICK)
    for g, addresses in enumerate(gateways_for(n)):
        specs = [RobotSpec(a, RobotState(0.0, 0.4 * a, 0.0, 0.0, 0.0)) for a in addresses]
        gws.append(Gateway(specs, FaultSchedule(), seed + g, policy="host"))
        streams.append(
            [
                b"".join(
                    protocol.encode_frame(
                        protocol.Command(
                            robot=a,
                            seq=(k + 1) & 0xFFFF,
                            duty_left=200 - 3 * a,
                            duty_right=180,
                            flags=int(protocol.CommandFlags.ENABLE),
                            expiry_ms=100,
                        )
                    )
                    for a in addresses
                )
                for k in range(ticks)
            ]
        )
    return gws, streams


def time_emulator(n: int, seconds: float, seed: int) -> float:
    gws, streams = build(n, seconds, seed)
    for gw in gws:
        gw.read()
    ticks = len(streams[0])
    start = time.perf_counter()
    for k in range(ticks):
        for gw, stream in zip(gws, streams, strict=True):
            gw.receive(stream[k])
            gw.read()
    wall = time.perf_counter() - start
    assert all(gw.now_us == ticks * 10_000 for gw in gws), "lockstep did not advance every tick"
    return seconds / wall


def time_physics(n: int, seconds: float, step: Callable[..., RobotState]) -> float:
    params = RobotParams()
    states = [RobotState(0.0, 0.4 * i, 0.0, 0.0, 0.0) for i in range(n)]
    ticks = round(seconds / TICK)
    start = time.perf_counter()
    for _ in range(ticks):
        states = [step(s, 0.7, 0.6, params, TICK) for s in states]
    return seconds / (time.perf_counter() - start)


def median_of(repeats: int, fn: Callable[[], float]) -> dict[str, float]:
    runs = [fn() for _ in range(repeats)]
    return {"median": statistics.median(runs), "min": min(runs), "max": max(runs)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=5.0, help="simulated seconds per emulator run")
    ap.add_argument("--repeats", type=int, default=5, help="runs per figure (the median is reported)")
    ap.add_argument("--seed", type=int, default=1, help="seed of the emulated team")
    ap.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    args = ap.parse_args(argv)
    results: dict[str, dict[str, object]] = {}
    for n in TEAM_SIZES:
        emu = median_of(args.repeats, lambda n=n: time_emulator(n, args.seconds, args.seed))
        naive_seconds = max(TICK, args.seconds * 4 / n / 5)  # the naive step is slow: a shorter run
        naive = median_of(args.repeats, lambda n=n, s=naive_seconds: time_physics(n, s, step_robot_reference))
        fast = median_of(args.repeats, lambda n=n: time_physics(n, args.seconds, step_robot))
        results[str(n)] = {
            "gateways": len(gateways_for(n)),
            "emulator": emu,
            "physics_fast": fast,
            "physics_naive": naive,
            "ratio_to_naive": emu["median"] / naive["median"],
        }
    report = {
        "unit": "simulated seconds per wall second (lockstep, 10 ms tick)",
        "baseline": "physics_naive: step_robot_reference (no substep caching), physics only",
        "seconds": args.seconds,
        "repeats": args.repeats,
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "target_at_4": TARGET_AT_4,
        "meets_target": results["4"]["emulator"]["median"] >= TARGET_AT_4,  # type: ignore[index]
        "robots": results,
    }
    if args.json:
        print(json.dumps(report, indent=1))
        return 0
    print(f"sim_robot lockstep speed, {report['unit']}; median of {args.repeats} (min..max)")
    print(
        f"{'robots':>6} {'gw':>3} {'emulator':>22} {'physics fast':>22} {'physics naive':>22} {'emu/naive':>9}"
    )
    for n, r in results.items():
        cells = []
        for key in ("emulator", "physics_fast", "physics_naive"):
            f = r[key]  # type: ignore[index]
            cells.append(f"{f['median']:8.1f} ({f['min']:.0f}..{f['max']:.0f})")
        print(
            f"{n:>6} {r['gateways']:>3} {cells[0]:>22} {cells[1]:>22} {cells[2]:>22} {r['ratio_to_naive']:>8.1f}x"
        )
    verdict = "meets" if report["meets_target"] else "misses"
    print(f"target: >= {TARGET_AT_4:.0f}x real time at 4 robots: {verdict}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
