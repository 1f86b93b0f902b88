"""Benchmark the 100 Hz host loop in real time against the emulator.

    python bench/loop.py [--duration S] [--robots N] [--json]

Starts ``daftc sim --realtime`` (the emulated gateway on the wall clock, behind a
loopback TCP socket) as a separate process, runs the mission loop on the monotonic
clock against it for S seconds (default 60), and reports the loop's period jitter
(p50, p99), overruns, compute time per tick and telemetry age.  Baseline in the same
run: a bare loop on the same clock doing no work, which shows what the machine's
scheduler alone costs.  Targets: p99 jitter <= 0.5 ms and zero overruns.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from host.cli_mission import DEMO_CONFIG  # noqa: E402
from host.config import parse_lab_config  # noqa: E402
from host.runtime.clock import WallClock  # noqa: E402
from host.runtime.loop import FixedRateLoop  # noqa: E402
from host.runtime.mission import Mission, MissionOptions  # noqa: E402
from sim_robot.spawn import SimProcess  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="seconds of real time (default 60)")
    parser.add_argument("--scenario", default="fault_free", help="emulator scenario (default fault_free)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    args = parser.parse_args(argv)
    text = DEMO_CONFIG.read_text()
    cfg = parse_lab_config(text)

    baseline = FixedRateLoop(WallClock(), cfg.loop.period_s)
    base_ticks = max(100, round(min(args.duration, 10.0) / cfg.loop.period_s))
    base = baseline.run(lambda k, t: True, max_ticks=base_ticks)

    with SimProcess(args.scenario, "socket://127.0.0.1:0", "--realtime") as sim:
        url = sim.endpoint
        mission = Mission(MissionOptions(cfg, url, config_text=text, clock="wall", duration_s=args.duration))
        summary = mission.run().summary
        stats = mission.stats_for_bench
    b = base.summary()
    loop = stats.summary()
    report = {
        "duration_s": args.duration,
        "robots": len(cfg.robots),
        "period_ms": cfg.loop.period_s * 1e3,
        "mission": {**loop, "telemetry_age_p99_ms": summary["loop"]["telemetry_age_p99_ms"],
                    "telemetry_received": sum(r["telemetry_received"] for r in summary["robots"])},
        "baseline_empty_loop": b,
        "jitter_p99_ratio_vs_baseline": (
            loop["jitter_p99_ms"] / b["jitter_p99_ms"] if b["jitter_p99_ms"] else None
        ),
        "targets": {"jitter_p99_ms": 0.5, "overruns": 0},
    }
    if args.json:
        print(json.dumps(report, indent=1))
        return 0
    print(f"host loop, {args.duration:g} s real time at {1e3 / report['period_ms']:.0f} Hz, "
          f"{report['robots']} robots, daftc sim --realtime over {url}")
    print(f"{'':<22} {'ticks':>7} {'overruns':>8} {'skipped':>7} {'jitter p50':>10} {'jitter p99':>10} "
          f"{'compute p50':>11} {'compute p99':>11}")
    for name, s in (("baseline (empty tick)", b), ("mission", loop)):
        print(f"{name:<22} {s['ticks']:>7} {s['overruns']:>8} {s['skipped_slots']:>7} "
              f"{s['jitter_p50_ms']:>8.3f}ms {s['jitter_p99_ms']:>8.3f}ms "
              f"{s['tick_compute_p50_ms']:>9.3f}ms {s['tick_compute_p99_ms']:>9.3f}ms")
    print(f"telemetry age p99 {report['mission']['telemetry_age_p99_ms']:.2f} ms "
          f"(upper bound: time since the command the sample names); "
          f"{report['mission']['telemetry_received']} samples received")
    return 0


if __name__ == "__main__":
    sys.exit(main())
