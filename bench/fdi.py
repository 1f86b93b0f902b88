"""Fault-diagnosis campaign: many randomised missions on the emulator, the FDI figures of issue 11.

    python bench/fdi.py [--quick] [--runs-faulty N] [--runs-free N] [--workers N] [--seed S]
                        [--config FILE] [--set KEY=VALUE ...] [--perturb-faulty] [--out FILE] [--json]

Every mission runs through the host's real code path (host.runtime.mission.Mission on sim://, in
lockstep, no run log), one mission per task in a pool of worker processes; the missions are drawn
from one campaign seed (sim_robot/campaign.py says how):

* faulty missions: a random robot, wheel and onset in [5, 25] s and a random fault: abrupt LOCE
  with zeta in [0.2, 0.9], an incipient ramp to such a zeta over 2-8 s, a dead motor, a motor stuck
  at a random duty (mix 50/20/15/15 %); nominal sensors and link unless --perturb-faulty; each
  lasts until 10 s after its fault is complete (at most 40 s);
* fault-free missions (30 s): sensor noise x 0.5-4 (localisation, each robot's IMU, encoder
  resolution), radio loss up to 20 % per attempt with bursts, arrival jitter on the gateway ->
  host frames (up to 50 % of the frames up to 20 ms late).

Figures (definitions in bench/fdi_stats.py):
  detection latency   ms from the onset to the tick that set `detected` on the faulty robot;
                      p50/p95 over abrupt faults with zeta >= 0.25, and over all faults (a missed
                      detection is +inf: its percentiles print "missed")
  isolation accuracy  share of missions whose first isolation after the onset is the faulty
                      robot's faulty wheel (abrupt zeta >= 0.25, and all)
  zeta error          |zeta_hat - zeta| for LOCE faults, zeta_hat = the faulty robot's summary.json
                      zeta_hat: the estimate at the END of the mission (frozen at exclusion for a
                      severe fault), 0 if never isolated; a ramp's zeta is its final value
  dead-motor zeta_hat the same zeta_hat for dead motors (target: every one >= 0.95)
  false alarms        rising edges of `detected` on a healthy robot (fault-free missions, the other
                      robots of faulty ones, the faulty robot before its onset); total and per
                      robot-hour of healthy time
Targets (issue 11) print beside the figures.  The fixed reference workload (bench/reference.py) is
timed before and after the campaign in the same run.  Exit status 0 even when targets are missed
(it is a measurement); 1 when a mission failed; 2 on bad arguments.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import csv  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from concurrent.futures import Future, ProcessPoolExecutor, as_completed  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.fdi_run import parse_override, run_one  # noqa: E402
from bench.fdi_stats import (  # noqa: E402
    RunResult,
    check_targets,
    detection_latency_ms,
    false_alarms,
    isolation_correct,
    summarise,
    zeta_error,
    zeta_estimate,
)
from bench.reference import reference_workload  # noqa: E402
from sim_robot.campaign import RunSpec, describe, generate_campaign  # noqa: E402

DEFAULT_CONFIG = ROOT / "host" / "demo.yaml"
QUICK_RUNS = 10  # faulty and fault-free missions of --quick
FULL_RUNS = 50


def _default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def _args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        prog="bench/fdi.py",
        description=__doc__.split("\n\n", 1)[0] + "\n\n" + __doc__.split("\n\n", 2)[2],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--quick", action="store_true",
                    help=f"{QUICK_RUNS} faulty + {QUICK_RUNS} fault-free missions (CI); "
                    "--runs-faulty/--runs-free still override")
    ap.add_argument("--runs-faulty", type=int, metavar="N",
                    help=f"faulty missions (default {FULL_RUNS}, {QUICK_RUNS} with --quick)")
    ap.add_argument("--runs-free", type=int, metavar="N",
                    help=f"fault-free missions (default {FULL_RUNS}, {QUICK_RUNS} with --quick)")
    ap.add_argument("--workers", type=int, default=_default_workers(), metavar="N",
                    help="worker processes, one mission per task (default: the CPUs this process may use)")
    ap.add_argument("--seed", type=int, default=1, metavar="S",
                    help="campaign seed: every mission and every random stream derive from it (default 1)")
    ap.add_argument("--config", default=str(DEFAULT_CONFIG), metavar="FILE",
                    help="base lab configuration (default host/demo.yaml: the shipped all-sensor estimator)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
                    help="override a configuration key (dotted path, YAML value), repeatable; e.g. "
                    "--set controller.estimator.ekf.measure_wheel_speeds=true")
    ap.add_argument("--perturb-faulty", action="store_true",
                    help="faulty missions get the fault-free missions' noise, loss and jitter too")
    ap.add_argument("--out", metavar="FILE",
                    help="per-mission results: FILE.csv (one row per mission) or FILE.json (everything)")
    ap.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    ap.add_argument("--from", dest="from_file", metavar="FILE.json",
                    help="run nothing: recompute and print the figures of a campaign saved with "
                    "--out FILE.json")
    ap.add_argument("--only", metavar="I,J,...",
                    help="run only these mission indices of the campaign (to re-run one that failed)")
    args = ap.parse_args(argv)
    if args.runs_faulty is None:
        args.runs_faulty = QUICK_RUNS if args.quick else FULL_RUNS
    if args.runs_free is None:
        args.runs_free = QUICK_RUNS if args.quick else FULL_RUNS
    if args.runs_faulty < 0 or args.runs_free < 0 or args.runs_faulty + args.runs_free == 0:
        ap.error("need at least one mission (--runs-faulty and --runs-free must be >= 0)")
    if args.workers < 1:
        ap.error("--workers must be >= 1")
    if args.seed < 0:
        ap.error("--seed must be >= 0")
    for o in args.overrides:
        try:
            parse_override(o)
        except ValueError as exc:
            ap.error(str(exc))
    if args.out and Path(args.out).suffix not in (".csv", ".json"):
        ap.error("--out must end in .csv or .json")
    try:
        args.config_text = Path(args.config).read_text(encoding="utf-8")
    except OSError as exc:
        ap.error(f"--config {args.config}: cannot read: {exc.strerror or exc}")
    if args.only:
        try:
            args.only = sorted({int(i) for i in args.only.split(",")})
        except ValueError:
            ap.error("--only takes comma-separated mission indices, e.g. 3,17")
    return args


def _check_config(args: argparse.Namespace, spec: RunSpec) -> str | None:
    """Build one mission's configuration in the parent, so a bad --config/--set fails at once."""
    from bench.fdi_run import config_text
    from host.config import parse_lab_config
    from protocol.errors import DaftcError

    try:
        parse_lab_config(config_text(args.config_text, args.overrides, spec), args.config)
    except (DaftcError, ValueError) as exc:
        return str(exc)
    return None


def _progress(done: int, total: int, started: float, spec: RunSpec, res: RunResult) -> None:
    elapsed = time.monotonic() - started
    eta = elapsed / done * (total - done)
    if not res.ok:
        what = f"FAILED: {res.error}"
    elif spec.fault is not None:
        lat = detection_latency_ms(spec, res)
        what = (f"detected {'missed' if math.isinf(lat) else f'{lat:.0f} ms'}, "
                f"isolated {'ok' if isolation_correct(spec, res) else 'WRONG'}, "
                f"zeta_hat {zeta_estimate(spec, res):.3f}")
        fa = false_alarms(spec, res)
        if fa:
            what += f", {len(fa)} false alarm(s)"
    else:
        fa = false_alarms(spec, res)
        what = f"{len(fa)} false alarm(s)" + (f" (robots {sorted({r for r, _ in fa})})" if fa else "")
    print(f"[{done:>3}/{total}] {elapsed:6.0f} s, eta {eta:4.0f} s | #{spec.index:03d} {describe(spec)[:70]} "
          f"-> {what} ({res.wall_s:.1f} s)", file=sys.stderr, flush=True)


def run_campaign(args: argparse.Namespace, specs: list[RunSpec]) -> list[RunResult]:
    """Every mission of ``specs`` in a process pool; results in the order of ``specs``."""
    results: dict[int, RunResult] = {}
    started = time.monotonic()
    if args.workers == 1:
        for i, spec in enumerate(specs):
            results[spec.index] = run_one(spec, args.config_text, args.overrides)
            _progress(i + 1, len(specs), started, spec, results[spec.index])
        return [results[s.index] for s in specs]
    # longest missions first: the pool ends together instead of waiting on one long straggler
    order = sorted(specs, key=lambda s: -s.duration_s)
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        futures: dict[Future[RunResult], RunSpec] = {
            pool.submit(run_one, s, args.config_text, args.overrides): s for s in order
        }
        for done, fut in enumerate(as_completed(futures), start=1):
            spec = futures[fut]
            try:
                res = fut.result()
            except Exception as exc:  # a worker died (e.g. killed): that mission failed, the rest go on
                res = RunResult(spec.index, spec.kind, ok=False, error=f"worker failed: {exc!r}")
            results[spec.index] = res
            _progress(done, len(specs), started, spec, res)
    return [results[s.index] for s in specs]


def _fmt(v: Any, unit: str = "", digits: int = 3) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, float):
        return f"{v:.{digits}f}{unit}"
    return f"{v}{unit}"


def _lat(p: dict[str, Any], missed: int) -> str:
    def one(v: float | None) -> str:
        return "missed" if v is None and missed else _fmt(v, "", 0)

    return f"{one(p['p50'])} / {one(p['p95'])}"


def print_table(out: dict[str, Any]) -> None:
    f = out
    missed = f["missed_detections"]
    print(f"fault-diagnosis campaign: seed {out['seed']}, {f['faulty_runs']} faulty + "
          f"{f['fault_free_runs']} fault-free missions ({len(f['failed_runs'])} failed), "
          f"{out['workers']} workers, wall {out['wall_time_s']:.0f} s")
    print(f"estimator: {out['config']}" + (f" with {' '.join(out['overrides'])}" if out["overrides"] else "")
          + (f" at commit {out['commit']}" if out.get("commit") else ""))
    print()
    print(f"{'kind':>8} {'runs':>5} | {'detection p50 / p95 ms':>22} {'missed':>6} | {'isolation':>9} | "
          f"{'zeta err p50 / p95':>18}")
    for kind, k in f["per_kind"].items():
        z = k["zeta_error"]
        zs = f"{_fmt(z['p50'])} / {_fmt(z['p95'])}" if z else "-"
        print(f"{kind:>8} {k['runs']:>5} | {_lat(k['detection_latency_ms'], k['missed']):>22} "
              f"{k['missed']:>6} | {100 * k['isolation_accuracy']:>8.0f}% | {zs:>18}")
    print(f"{'all':>8} {f['faulty_runs']:>5} | {_lat(f['detection_latency_ms_all'], missed['all']):>22} "
          f"{missed['all']:>6} | {_fmt_pct(f['isolation_accuracy_all'])} | "
          f"{_fmt(f['zeta_error']['p50'])} / {_fmt(f['zeta_error']['p95'])}")
    print()
    fa = f["false_alarms"]
    print(f"false alarms: {fa['fault_free_runs']} in fault-free missions "
          f"({fa['fault_free_runs_with_alarm']} of {f['fault_free_runs']} missions), "
          f"{fa['faulty_runs']} on healthy robots of faulty missions; "
          f"{_fmt(fa['per_robot_hour'], '', 2)} per robot-hour over "
          f"{fa['healthy_robot_hours']:.2f} robot-hours")
    d = f["dead_motor_zeta_hat"]
    print(f"dead motor zeta_hat: min {_fmt(d['min'])}, p50 {_fmt(d['p50'])} over {d['runs']} missions")
    print()
    print(f"{'target (issue 11)':<40} {'figure':>10} {'limit':>8}  result")
    for t in out["targets"]:
        v = t["value"]
        key = t["figure"]
        if v is None and key.startswith("detection_latency_ms") and missed["abrupt_strict"]:
            shown = "missed"
        elif key == "isolation_accuracy":
            shown = _fmt_pct(v).strip()
        else:
            shown = _fmt(v, "", 0 if "latency" in key else 3)
        shown_limit = f"{100 * t['limit']:g}%" if key == "isolation_accuracy" else f"{t['limit']:g}"
        limit = f"{'<=' if t['sense'] == 'max' else '>='} {shown_limit}"
        print(f"{t['label']:<40} {shown:>10} {limit:>8}  {'pass' if t['met'] else 'FAIL'}")
    print()
    ref = out["reference"]
    print(f"reference workload: {ref['before']['reference_ms']:.0f} ms before, "
          f"{ref['after']['reference_ms']:.0f} ms after the campaign (median of "
          f"{ref['before']['repeats']}); mission CPU {out['mission_cpu_s']:.0f} s, "
          f"simulated {out['simulated_s']:.0f} s")
    for fr in f["failed_runs"]:
        print(f"FAILED mission {fr['index']} ({fr['kind']}): {fr['error']}")


def _fmt_pct(v: float | None) -> str:
    return f"{'n/a':>9}" if v is None else f"{100 * v:>8.0f}%"


def write_out(path: Path, specs: list[RunSpec], results: list[RunResult], figures: dict[str, Any]) -> None:
    """Per-mission results, written atomically (temp file + os.replace)."""
    tmp = path.with_name(path.name + ".tmp")
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".json":
        from dataclasses import asdict

        doc = {"figures": figures,
               "missions": [{"spec": asdict(s), "description": describe(s), "result": r.as_dict()}
                            for s, r in zip(specs, results, strict=True)]}
        tmp.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    else:
        with tmp.open("w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(["index", "kind", "ok", "robot", "wheel", "onset_s", "zeta", "ramp_s", "duty",
                        "duration_s", "detection_latency_ms", "isolation_correct", "zeta_hat", "zeta_error",
                        "false_alarms", "wall_s", "cpu_s", "description", "error"])
            for s, r in zip(specs, results, strict=True):
                f = s.fault
                row: list[Any] = [s.index, s.kind, r.ok]
                row += [f.robot, f.wheel, f.onset_s, f.zeta, f.ramp_s, f.duty] if f else [""] * 6
                row.append(s.duration_s)
                if r.ok and f is not None:
                    lat = detection_latency_ms(s, r)
                    ze = zeta_error(s, r)
                    row += ["" if math.isinf(lat) else round(lat, 3), isolation_correct(s, r),
                            zeta_estimate(s, r), "" if ze is None else round(ze, 5)]
                else:
                    row += [""] * 4
                row += [len(false_alarms(s, r)) if r.ok else "", round(r.wall_s, 3), round(r.cpu_s, 3),
                        describe(s), r.error or ""]
                w.writerow(row)
    os.replace(tmp, path)


def _from_file(args: argparse.Namespace) -> int:
    """Figures of a saved campaign (--out FILE.json), recomputed with this version's statistics."""
    from bench.fdi_stats import result_from_dict
    from sim_robot.campaign import spec_from_dict

    try:
        doc = json.loads(Path(args.from_file).read_text(encoding="utf-8"))
        specs = [spec_from_dict(m["spec"]) for m in doc["missions"]]
        results = [result_from_dict(m["result"]) for m in doc["missions"]]
        saved = doc["figures"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        print(f"bench/fdi.py: error: --from {args.from_file}: not a campaign saved with --out FILE.json "
              f"({exc!r})", file=sys.stderr)
        return 2
    figures = summarise(zip(specs, results, strict=True))
    keep = ("seed", "workers", "config", "overrides", "perturb_faulty", "wall_time_s", "mission_cpu_s",
            "simulated_s", "reference", "python", "machine", "commit")
    out = {"benchmark": "fdi", **figures, "targets": check_targets(figures),
           **{k: saved.get(k) for k in keep}, "from_file": args.from_file}
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print_table(out)
    return 1 if figures["failed_runs"] else 0


def _commit() -> str | None:
    """The git commit of this checkout (what estimator the figures belong to), or None."""
    import subprocess

    try:
        done = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=False, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    if done.returncode != 0:
        return None
    return done.stdout.strip() or None


def main(argv: list[str] | None = None) -> int:
    args = _args(argv)
    if args.from_file:
        return _from_file(args)
    specs = generate_campaign(args.seed, args.runs_faulty, args.runs_free, perturb_faulty=args.perturb_faulty)
    if args.only:
        bad = [i for i in args.only if i >= len(specs)]
        if bad:
            print(f"bench/fdi.py: error: --only {bad}: the campaign has missions 0..{len(specs) - 1}",
                  file=sys.stderr)
            return 2
        specs = [s for s in specs if s.index in args.only]
    problem = _check_config(args, specs[0])
    if problem is not None:
        print(f"bench/fdi.py: error: {problem}", file=sys.stderr)
        return 2
    import host.runtime.mission  # noqa: F401  (imported before the pool forks: workers start warm)

    print(f"bench/fdi.py: {len(specs)} missions on {args.workers} workers (seed {args.seed})",
          file=sys.stderr, flush=True)
    ref_before = reference_workload(repeats=3)
    t0 = time.monotonic()
    results = run_campaign(args, specs)
    wall = time.monotonic() - t0
    ref_after = reference_workload(repeats=3)
    figures = summarise(zip(specs, results, strict=True))
    out: dict[str, Any] = {
        "benchmark": "fdi",
        **figures,
        "targets": check_targets(figures),
        "seed": args.seed,
        "workers": args.workers,
        "config": os.path.relpath(args.config, ROOT) if Path(args.config).is_absolute() else args.config,
        "overrides": args.overrides,
        "perturb_faulty": args.perturb_faulty,
        "wall_time_s": wall,
        "mission_cpu_s": sum(r.cpu_s for r in results),
        "simulated_s": sum(r.duration_s for r in results),
        "reference": {"before": ref_before, "after": ref_after},
        "python": platform.python_version(),
        "machine": platform.machine(),
        "commit": _commit(),
    }
    if args.out:
        write_out(Path(args.out), specs, results, out)
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print_table(out)
    return 1 if figures["failed_runs"] else 0


if __name__ == "__main__":
    sys.exit(main())
