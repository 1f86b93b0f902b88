"""Collision campaign (issue 17): randomised runs with the safety filter on and off.

    python bench/collisions.py [--quick] [--runs N] [--seed S] [--workers N] [--scenarios] [--json]

Every run is drawn from one seed (bench/collisions_run.py says how: team size 4-16 in a grid
formation, one or two random faults with random onsets (LOCE, dead or stuck motors), sensor noise,
per-robot bursty link loss that loses measurements and commands alike) and flown twice, once with
``controller.safety.enabled`` and once without, in a pool of worker processes.  The TRUE
(emulated) centre distances are measured every tick.

Figures (one JSON object with --json; every figure over all runs):
  runs                   runs flown (each twice)
  d_min_m                the filter's d_min (controller.safety.d_min)
  min_separation_m       smallest centre distance of any pair in any run, with and without
  collisions             pairs (per run) that came closer than the robots' radius sum (contact)
  below_d_min            pairs that came closer than d_min - 5 mm
  filter_active_fraction robot-ticks whose duties the filter changed / robot-ticks driven
  formation_error_rms_m  rms over ticks after the first second of the max over member pairs of
                         |(p_i - p_j) - (r_i - r_j)| (true positions)
  false_alarms           robots the estimator detected as faulty while healthy (no fault on them, or
                         before its onset), each counted once per run (runs_with_false_alarms: runs)
  filter_ms              the filter's own time per tick (p50, p99, max over ticks of all runs)
each as {"with_filter": .., "without_filter": ..} where both exist.  With --scenarios the four
shipped scenarios (sim_robot/scenarios: excluded_in_path, formations_crossing, partial_fault_turn,
dead_motor_spin) are also flown through the host's real code path (host.runtime.mission on sim://),
on and off.  Targets: with the filter collisions = 0 and min_separation_m >= d_min_m - 0.005.  The
fixed reference workload (bench/reference.py) is timed before and after.  Exit status 0 even when a
target is missed (it is a measurement); 1 when a run failed; 2 on bad arguments.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from bench.collisions_run import DURATION_S, RunOutcome, generate_runs, run_one  # noqa: E402
from bench.collisions_scenarios import SCENARIOS, ScenarioOutcome, run_scenario  # noqa: E402
from bench.reference import reference_workload  # noqa: E402

FULL_RUNS = 50
QUICK_RUNS = 6
QUICK_DURATION_S = 6.0


def _workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def _side(results: list[RunOutcome]) -> dict[str, Any]:
    ok = [r for r in results if r.ok]
    sq = sum(r.formation_sq for r in ok)
    ticks = sum(r.formation_ticks for r in ok)
    ms = np.concatenate([np.asarray(r.filter_ms) for r in ok]) if ok else np.zeros(0)
    return {
        "min_separation_m": min((r.min_separation_m for r in ok), default=math.inf),
        "collisions": sum(r.collisions for r in ok),
        "runs_with_collisions": sum(r.collisions > 0 for r in ok),
        "below_d_min": sum(r.below_d_min for r in ok),
        "filter_active_fraction": float(np.mean([r.active_fraction for r in ok])) if ok else 0.0,
        "formation_error_rms_m": math.sqrt(sq / ticks) if ticks else 0.0,
        "infeasible": sum(r.infeasible for r in ok),
        "false_alarms": sum(r.false_alarms for r in ok),
        "runs_with_false_alarms": sum(r.false_alarms > 0 for r in ok),
        "filter_ms": {"p50": float(np.median(ms)), "p99": float(np.percentile(ms, 99)),
                      "max": float(ms.max())} if len(ms) else None,
        "failed": [r.error for r in results if not r.ok],
    }


def summarise(on: list[RunOutcome], off: list[RunOutcome], d_min: float) -> dict[str, Any]:
    a, b = _side(on), _side(off)
    both = ("min_separation_m", "collisions", "runs_with_collisions", "below_d_min",
            "filter_active_fraction", "formation_error_rms_m", "false_alarms", "runs_with_false_alarms")
    out: dict[str, Any] = {"runs": len(on), "d_min_m": d_min}
    for k in both:
        out[k] = {"with_filter": a[k], "without_filter": b[k]}
    out["infeasible_qps"] = a["infeasible"]
    out["filter_ms"] = a["filter_ms"]
    out["team_sizes"] = sorted({r.n for r in on})
    out["failed"] = a["failed"] + b["failed"]
    out["targets"] = {
        "collisions_zero": a["collisions"] == 0,
        "min_separation_ok": a["min_separation_m"] >= d_min - 0.005,
        "filter_off_shows_collisions": b["collisions"] > 0,
    }
    return out


def _scenario_dict(res: list[ScenarioOutcome]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for r in res:
        side = "with_filter" if r.safety else "without_filter"
        out.setdefault(r.name, {})[side] = {
            "ok": r.ok, "error": r.error, "min_separation_m": r.min_separation_m, "min_at_s": r.min_at_s,
            "collisions": r.collisions, "active_ticks": r.active_ticks, "ticks": r.ticks,
            "formation_error_rms_m": r.formation_error_rms_m, "outcome": r.outcome}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help=f"{QUICK_RUNS} runs of {QUICK_DURATION_S:.0f} s (CI)")
    ap.add_argument("--runs", type=int, default=None, help=f"runs (default {FULL_RUNS})")
    ap.add_argument("--seed", type=int, default=17)
    ap.add_argument("--workers", type=int, default=_workers())
    ap.add_argument("--scenarios", action="store_true",
                    help="also fly the four shipped scenarios, on and off")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    n_runs = args.runs if args.runs is not None else QUICK_RUNS if args.quick else FULL_RUNS
    if n_runs < 1 or args.workers < 1 or args.seed < 0:
        ap.error("--runs and --workers must be >= 1, --seed >= 0")
    from host.control.safety_config import SafetyConfig

    ref_before = reference_workload()
    draws = generate_runs(args.seed, n_runs, QUICK_DURATION_S if args.quick else DURATION_S)
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        on_f = [pool.submit(run_one, d, True) for d in draws]
        off_f = [pool.submit(run_one, d, False) for d in draws]
        sc_f = [pool.submit(run_scenario, name, s, QUICK_DURATION_S if args.quick else None)
                for name in SCENARIOS for s in (True, False)] if args.scenarios else []
        on, off = [f.result() for f in on_f], [f.result() for f in off_f]
        scen = [f.result() for f in sc_f]
    wall = time.perf_counter() - t0
    ref_after = reference_workload()
    out = summarise(on, off, SafetyConfig().d_min)
    out.update(benchmark="collisions", seed=args.seed, quick=args.quick, workers=args.workers,
               duration_s=draws[0].duration_s, wall_s=wall, python=platform.python_version(),
               numpy=np.__version__, reference_ms=ref_before["reference_ms"],
               reference_after_ms=ref_after["reference_ms"])
    if scen:
        out["scenarios"] = _scenario_dict(scen)
        out["failed"] += [r.error for r in scen if not r.ok]
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        _table(out)
    return 1 if out["failed"] else 0


def _table(out: dict[str, Any]) -> None:
    print(f"collision campaign: {out['runs']} runs x 2 (filter on / off), team sizes {out['team_sizes']}, "
          f"{out['duration_s']:.0f} s each, seed {out['seed']}, {out['workers']} workers, "
          f"{out['wall_s']:.0f} s")
    print(f"{'':>26} | {'with filter':>12} | {'without':>12}")
    for key, fmt in (("min_separation_m", "{:.3f}"), ("collisions", "{}"), ("runs_with_collisions", "{}"),
                     ("below_d_min", "{}"), ("filter_active_fraction", "{:.4f}"),
                     ("formation_error_rms_m", "{:.3f}"), ("false_alarms", "{}"),
                     ("runs_with_false_alarms", "{}")):
        v = out[key]
        print(f"{key:>26} | {fmt.format(v['with_filter']):>12} | {fmt.format(v['without_filter']):>12}")
    print(f"d_min {out['d_min_m']:.3f} m; QPs without a solution (least violation taken): "
          f"{out['infeasible_qps']}")
    if out["filter_ms"]:
        f = out["filter_ms"]
        print(f"filter time per tick: p50 {f['p50']:.3f} ms, p99 {f['p99']:.3f} ms, max {f['max']:.3f} ms")
    for name, sides in out.get("scenarios", {}).items():
        for side, r in sides.items():
            print(f"scenario {name:<20} {side:<15} min {r['min_separation_m']:.3f} m, "
                  f"collisions {r['collisions']}, active {r['active_ticks']}/{r['ticks']} ticks, "
                  f"formation rms {r['formation_error_rms_m']:.3f} m, {r['outcome'] or r['error']}")
    t = out["targets"]
    print(f"targets: collisions = 0 {'met' if t['collisions_zero'] else 'NOT met'}; "
          f"min separation >= d_min - 5 mm {'met' if t['min_separation_ok'] else 'NOT met'}; "
          f"filter off shows collisions: "
          f"{'yes' if t['filter_off_shows_collisions'] else 'no'}")
    print(f"reference workload: {out['reference_ms']:.1f} ms before, "
          f"{out['reference_after_ms']:.1f} ms after")
    for e in out["failed"]:
        print(f"FAILED: {e}")


if __name__ == "__main__":
    sys.exit(main())
