"""Benchmark the 100 Hz host loop in real time against the emulator.

    python bench/loop.py [--duration S] [--priority P] [--cpu N] [--probe-seconds S] [--json]

Starts ``daftc sim --realtime`` (the emulated gateway on the wall clock, behind a loopback
TCP socket) as a separate process, runs the mission loop on the monotonic clock against it
for S seconds (default 60) as ``daftc run`` does (run log written, ``loop.realtime`` applied:
by default SCHED_FIFO 50 and locked memory, the loop pinned to the last CPU and the emulator
to the others), and reports the loop's period jitter (p50, p99), overruns, compute per tick
and telemetry age.  Targets: p99 jitter <= 0.5 ms and zero overruns.

Two baselines in the same process, with the same real-time settings:

- an empty tick on the same fixed-rate loop: what the machine's scheduler alone costs;
- a stall probe: the loop's thread spins reading the clock for ``--probe-seconds`` (in
  0.5 s bursts, clear of the kernel's RT throttling) and counts the gaps in which it did
  not run at all.  A gap the loop cannot see the cause of (no other task ran, no page fault)
  is the machine stalling, e.g. a VM's host; one longer than the period minus a tick's
  compute makes a tick overrun whatever the code does.

Every slow tick (overrun or skipped deadline) is listed with what the OS did meanwhile
(thread CPU time, time waiting for a CPU, preemptions, page faults) and with the time the
controller took for that tick live and when the run log is replayed (``daftc replay``): a
tick whose replay is as fast as usual was not slow because of its own work.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from host.cli_mission import DEMO_CONFIG  # noqa: E402
from host.config import parse_lab_config  # noqa: E402
from host.replay import replay  # noqa: E402
from host.runtime.clock import WallClock  # noqa: E402
from host.runtime.loop import FixedRateLoop, SlowTick  # noqa: E402
from host.runtime.mission import Mission, MissionOptions  # noqa: E402
from host.runtime.realtime import RealtimeRequest, apply_realtime  # noqa: E402
from host.runtime.thread_usage import ThreadUsageProbe  # noqa: E402
from sim_robot.spawn import SimProcess  # noqa: E402

GAP_BINS_MS = (1.0, 5.0, 10.0)


def stall_probe(seconds: float, burst_s: float = 0.5, rest_s: float = 0.02) -> dict[str, Any]:
    """Spin on the clock for ``seconds`` (bursts of ``burst_s``) and record every gap > 1 ms.

    A gap is explained when, across it, the thread waited for a CPU (another task ran) or
    faulted; the rest are the machine not running the thread at all."""
    probe = ThreadUsageProbe()
    gaps: list[tuple[float, float, bool]] = []  # (at s, gap ms, explained by the OS?)
    t_start = time.monotonic_ns()
    spun = 0
    bursts = max(1, math.ceil(seconds / burst_s))
    try:
        for _ in range(bursts):
            u_prev = probe.now()
            prev = b0 = last_sample = time.monotonic_ns()
            burst_end = b0 + int(seconds / bursts * 1e9)
            while prev < burst_end:
                now = time.monotonic_ns()
                if now - prev > 1_000_000:
                    u = probe.now()
                    d = u - u_prev
                    explained = d.wait_s > 0.5e-3 or d.minor_faults + d.major_faults > 0
                    gaps.append(((prev - t_start) / 1e9, (now - prev) / 1e6, explained))
                    now = time.monotonic_ns()
                    u_prev = u
                elif now - last_sample > 100_000:  # keep the OS view fresh (every 0.1 ms, ~3 us)
                    u_prev = probe.now()
                    last_sample = now = time.monotonic_ns()
                prev = now
            spun += prev - b0
            time.sleep(rest_s)
    finally:
        probe.close()
    unexplained = [g for _, g, e in gaps if not e]
    return {
        "seconds": spun / 1e9,
        "gaps_over_ms": {f"{b:g}": sum(g > b for _, g, _e in gaps) for b in GAP_BINS_MS},
        "unexplained_gaps_over_ms": {f"{b:g}": sum(g > b for g in unexplained) for b in GAP_BINS_MS},
        "max_gap_ms": max((g for _, g, _e in gaps), default=0.0),
        "gaps": [{"at_s": round(a, 3), "ms": round(g, 2), "explained": e} for a, g, e in gaps if g > 3],
    }


def cpu_steal_s(cpu: int | None) -> float:
    """Time the VM's host took from ``cpu`` (all CPUs if None) since boot, from /proc/stat's steal
    column; 0 where the kernel does not report it."""
    name = "cpu" if cpu is None else f"cpu{cpu}"
    try:
        with open("/proc/stat") as f:
            for line in f:
                fields = line.split()
                if fields and fields[0] == name:
                    return int(fields[8]) / os.sysconf("SC_CLK_TCK") if len(fields) > 8 else 0.0
    except OSError:
        pass
    return 0.0


def _cause(slow: SlowTick, live_ms: float | None, replay_ms: float | None, usual_ms: float) -> str:
    """Why a tick was slow, from what the OS saw and from replaying its work."""
    u, lost_s = slow.usage, slow.lost_s
    if u is not None and lost_s is not None:
        if u.wait_s > 1e-3:
            return "preempted"
        if u.minor_faults + u.major_faults > 0:
            return "page faults"
        if lost_s > 1e-3:
            return "blocked (I/O)" if u.voluntary_switches else "stolen (VM)"
    if replay_ms is not None and live_ms is not None and replay_ms <= 3 * usual_ms < live_ms:
        return "slow CPU"  # the same work, replayed, is as fast as usual
    return "own work?"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="seconds of real time (default 60)")
    parser.add_argument("--scenario", default="fault_free", help="emulator scenario (default fault_free)")
    parser.add_argument("--priority", type=int, default=50,
                        help="loop.realtime.priority: SCHED_FIFO priority, 0: normal scheduling (default 50)")
    cpus = sorted(os.sched_getaffinity(0))
    parser.add_argument("--cpu", type=int, default=cpus[-1] if len(cpus) > 1 else -1,
                        help="pin the loop to this CPU and the emulator to the others; -1: no pinning "
                             f"(default {cpus[-1] if len(cpus) > 1 else -1})")
    parser.add_argument("--no-lock-memory", action="store_true", help="do not mlockall")
    parser.add_argument("--no-log", action="store_true", help="do not write the run log (no replay column)")
    parser.add_argument("--probe-seconds", type=float, default=20.0,
                        help="seconds of the stall probe baseline (default 20; 0 skips it)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    args = parser.parse_args(argv)

    text = DEMO_CONFIG.read_text()
    cfg = parse_lab_config(text)
    request = RealtimeRequest(
        priority=args.priority,
        cpus=(args.cpu,) if args.cpu >= 0 else (),
        lock_memory=not args.no_lock_memory,
    )
    cfg = replace(cfg, loop=replace(cfg.loop, realtime=request))
    say = (lambda msg: None) if args.json else (lambda msg: print(msg, file=sys.stderr, flush=True))

    with tempfile.TemporaryDirectory(prefix="daftc-bench-loop-") as tmp, \
            SimProcess(args.scenario, "socket://127.0.0.1:0", "--realtime") as sim:
        assert sim.proc is not None
        if args.cpu >= 0:
            os.sched_setaffinity(sim.proc.pid, set(cpus) - {args.cpu})

        rt = apply_realtime(request)  # the baselines run as the mission's loop will
        try:
            say("baseline: empty tick, 10 s ...")
            baseline = FixedRateLoop(WallClock(), cfg.loop.period_s)
            base = baseline.run(lambda k, t: True, max_ticks=max(100, round(10.0 / cfg.loop.period_s)))
            probe = None
            if args.probe_seconds > 0:
                say(f"baseline: stall probe, {args.probe_seconds:g} s ...")
                probe = stall_probe(args.probe_seconds)
        finally:
            rt.restore()

        log = None if args.no_log else Path(tmp) / "log.mcap"
        mission = Mission(MissionOptions(cfg, sim.endpoint, config_text=text, clock="wall",
                                         duration_s=args.duration, log_path=log))
        live: dict[int, float] = {}  # tick -> the controller's time in it
        controller_tick = mission.controller.tick

        def timed_tick(meas: Any, dt: float) -> Any:
            t0 = time.perf_counter()
            out = controller_tick(meas, dt)
            live[round(mission._tick_t / mission.period)] = time.perf_counter() - t0
            return out

        mission.controller.tick = timed_tick  # type: ignore[method-assign]
        say(f"mission: {args.duration:g} s real time against daftc sim --realtime ...")
        loop_cpu = args.cpu if args.cpu >= 0 else None
        steal0 = cpu_steal_s(loop_cpu)
        summary = mission.run().summary
        stolen_s = cpu_steal_s(loop_cpu) - steal0
        stats = mission.stats_for_bench
        replayed = replay(log).tick_seconds if log is not None else {}

    usual_ms = statistics.median(live.values()) * 1e3 if live else 0.0
    slow_rows = []
    for s in stats.slow_ticks:
        live_ms = live[s.k] * 1e3 if s.k in live else None
        rep_ms = replayed[s.k] * 1e3 if s.k in replayed else None
        slow_rows.append({
            "k": s.k, "tick_ms": s.duration_s * 1e3, "missed": s.missed,
            "overrun": s.duration_s > stats.period,
            **(s.usage.as_dict() if s.usage else {}),
            "lost_ms": None if s.lost_s is None else s.lost_s * 1e3,
            "controller_live_ms": live_ms, "controller_replayed_ms": rep_ms,
            "cause": _cause(s, live_ms, rep_ms, usual_ms),
        })
    causes: dict[str, int] = {}
    for row in slow_rows:
        if row["overrun"]:
            causes[row["cause"]] = causes.get(row["cause"], 0) + 1
    b, loop = base.summary(), stats.summary()
    report = {
        "duration_s": args.duration,
        "robots": len(cfg.robots),
        "period_ms": cfg.loop.period_s * 1e3,
        "realtime": summary["loop"]["realtime"],
        "emulator_cpus": sorted(set(cpus) - {args.cpu}) if args.cpu >= 0 else cpus,
        "run_log": log is not None,
        "mission": {**loop, "telemetry_age_p99_ms": summary["loop"]["telemetry_age_p99_ms"],
                    "telemetry_received": sum(r["telemetry_received"] for r in summary["robots"]),
                    "controller_p50_ms": usual_ms},
        "overruns_by_cause": causes,
        "steal_during_mission_ms": {"cpu": loop_cpu, "ms": stolen_s * 1e3},
        "slow_ticks": slow_rows,
        "baseline_empty_loop": b,
        "jitter_p99_ratio_vs_baseline": (
            loop["jitter_p99_ms"] / b["jitter_p99_ms"] if b["jitter_p99_ms"] else None
        ),
        "stall_probe": probe,
        "targets": {"jitter_p99_ms": 0.5, "overruns": 0},
        "targets_met": {"jitter_p99_ms": loop["jitter_p99_ms"] <= 0.5, "overruns": loop["overruns"] == 0},
    }
    if args.json:
        print(json.dumps(report, indent=1))
        return 0
    _print_table(report, sim.endpoint)
    return 0


def _ms(v: float | None) -> str:
    return "-" if v is None else f"{v:.2f}"


def _print_table(r: dict[str, Any], url: str) -> None:
    rt = r["realtime"]
    sched = f"SCHED_FIFO {rt['priority']}" if rt["priority"] else "normal scheduling"
    pin = f"CPU {rt['cpus'][0]}" if rt["cpus"] else "any CPU"
    print(f"host loop, {r['duration_s']:g} s real time at {1e3 / r['period_ms']:.0f} Hz, "
          f"{r['robots']} robots, daftc sim --realtime over {url}")
    print(f"loop thread: {sched}, {pin}, memory {'locked' if rt['memory_locked'] else 'not locked'}; "
          f"emulator on CPUs {r['emulator_cpus']}; run log {'written' if r['run_log'] else 'off'}")
    for w in rt["warnings"]:
        print(f"  warning: {w}")
    print(f"{'':<22} {'ticks':>7} {'overruns':>8} {'skipped':>7} {'jitter p50':>10} {'jitter p99':>10} "
          f"{'compute p50':>11} {'compute p99':>11}")
    for name, s in (("baseline (empty tick)", r["baseline_empty_loop"]), ("mission", r["mission"])):
        print(f"{name:<22} {s['ticks']:>7} {s['overruns']:>8} {s['skipped_slots']:>7} "
              f"{s['jitter_p50_ms']:>8.3f}ms {s['jitter_p99_ms']:>8.3f}ms "
              f"{s['tick_compute_p50_ms']:>9.3f}ms {s['tick_compute_p99_ms']:>9.3f}ms")
    m = r["mission"]
    print(f"telemetry age p99 {m['telemetry_age_p99_ms']:.2f} ms (upper bound: time since the command "
          f"the sample names); {m['telemetry_received']} samples received; "
          f"controller p50 {m['controller_p50_ms']:.3f} ms")
    st = r["steal_during_mission_ms"]
    where = f"CPU {st['cpu']}" if st["cpu"] is not None else "all CPUs"
    print(f"time the VM host took from {where} during the mission (/proc/stat steal): {st['ms']:.0f} ms")
    p = r["stall_probe"]
    if p is not None:
        g, u = p["gaps_over_ms"], p["unexplained_gaps_over_ms"]
        print(f"stall probe ({p['seconds']:.1f} s spinning on the loop's CPU): gaps > 1/5/10 ms: "
              f"{g['1']}/{g['5']}/{g['10']}, of which unexplained by the OS {u['1']}/{u['5']}/{u['10']}; "
              f"longest {p['max_gap_ms']:.1f} ms")
    if r["slow_ticks"]:
        print("slow ticks:")
        print(f"  {'k':>6} {'tick':>7} {'missed':>6} {'cpu':>6} {'waited':>6} {'lost':>6} {'preempt':>7} "
              f"{'blocks':>6} {'faults':>6} {'ctrl live':>9} {'replayed':>8}  cause   (ms; lost: neither "
              f"running nor waiting)")
        for s in r["slow_ticks"]:
            faults = s.get("minor_faults", 0) + s.get("major_faults", 0)
            cause = s["cause"] if s["overrun"] else "(not an overrun)"
            print(f"  {s['k']:>6} {s['tick_ms']:>7.2f} {s['missed']:>6} {_ms(s.get('cpu_ms')):>6} "
                  f"{_ms(s.get('wait_ms')):>6} {_ms(s['lost_ms']):>6} "
                  f"{s.get('involuntary_switches', '-'):>7} {s.get('voluntary_switches', '-'):>6} "
                  f"{faults:>6} {_ms(s['controller_live_ms']):>9} "
                  f"{_ms(s['controller_replayed_ms']):>8}  {cause}")
    met = r["targets_met"]
    causes = ", ".join(f"{n} {c}" for c, n in r["overruns_by_cause"].items()) or "none"
    print(f"targets: jitter p99 <= 0.5 ms {'met' if met['jitter_p99_ms'] else 'NOT met'}; "
          f"zero overruns {'met' if met['overruns'] else 'NOT met'} (overruns by cause: {causes})")


if __name__ == "__main__":
    sys.exit(main())
