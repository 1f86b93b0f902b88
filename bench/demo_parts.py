"""Benchmark the mission loop's bookkeeping fast paths against their plain references, on the demo's
own inputs, in one process (interleaved rounds: the same load on both).

    python bench/demo_parts.py [--duration S] [--rounds N] [--json]

Runs ``daftc demo --no-plots`` in this process for S simulated seconds (default 60, the shipped
demo) and captures, as they happen, the inputs of:

* ``odometry``: every ``OdometryTracker.on_telemetry`` / ``on_pose`` call (~24 000 TELEMETRY and as
  many POSE in 60 s), replayed into a fresh tracker with ``on_telemetry`` (fast) and with
  ``on_telemetry_reference`` (plain);
* ``figures_finish``: ``FigureData.finish`` (what the figures wait for after the mission) of the
  demo's records as the log writer feeds them, compacted every ``_COMPACT_EVERY_RECORDS`` records
  while they come in (fast) or never (plain; compaction's own cost, spread over the mission, is not
  in the row);
* ``formation_error``: the team's formation error of every ``MissionRecord.tick`` (from the
  controller's diagnostics of the tick, copied), by ``formation_error`` (fast) and
  ``formation_error_reference`` (plain, numpy's norm).

Each row: the thread CPU seconds of one replay of all captured calls, the minimum over ``--rounds``
interleaved rounds (plain, fast, plain, fast, ...; the garbage collector off), and the ratio.  The
replays also check that both give the same results (the same pending Measurements, the same formation
errors bit for bit), so a row is never a figure for a fast path that differs.  The reference
workload (bench/reference.py) is timed before and after.

This isolates the bookkeeping from the controller and the emulator, whose CPU on a shared machine
swamps a difference of a few tenths of a second in ``bench/demo.py``'s end-to-end figures.
"""

from __future__ import annotations

import argparse
import copy
import gc
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.reference import reference_workload  # noqa: E402


def _snapshot(diagnostics: dict[int, Any]) -> dict[int, SimpleNamespace]:
    out = {}
    for r, d in diagnostics.items():
        diag = d.diagnosis
        fields = {name: copy.copy(getattr(diag, name)) for name in
                  ("detected", "isolated", "p_fault", "zeta", "severity", "gap_count", "measured",
                   "probabilities", "theta_hat", "pose")}
        out[r] = SimpleNamespace(diagnosis=SimpleNamespace(**fields), status=copy.copy(d.status),
                                 eta_in=tuple(d.eta_in))
    return out


def capture(duration_s: float) -> dict[str, Any]:
    """Run the demo in this process and keep the bookkeeping's inputs."""
    import host.cli
    from host.runtime.mission_record import MissionRecord
    from host.runtime.odometry import OdometryTracker
    from host.runtime.runlog_process import RunLogProcess

    got: dict[str, Any] = {"odometry": [], "record": [], "tracker": None, "robots": None, "period": None,
                           "log": []}
    on_tel, on_pose, tick = OdometryTracker.on_telemetry, OdometryTracker.on_pose, MissionRecord.tick
    write = RunLogProcess.write

    def logged(self: RunLogProcess, topic: str, t: float, record: dict[str, Any]) -> None:
        got["log"].append((topic, round(t * 1e9), copy.deepcopy(record)))
        write(self, topic, t, record)

    def tel(self: OdometryTracker, *args: Any) -> None:
        if got["tracker"] is None:
            got["tracker"] = (list(self.state), self.cfg, self.r, self.L, self.clock_window, self.wheel_scale)
        got["odometry"].append(("t", args))
        on_tel(self, *args)

    def pose(self: OdometryTracker, *args: Any) -> None:
        got["odometry"].append(("p", args))
        on_pose(self, *args)

    def rec(self: MissionRecord, k: int, t: float, cmds: list[Any]) -> None:
        got["robots"], got["period"] = self.robots, self.period
        got["record"].append((k, t, list(cmds), _snapshot(self.controller.diagnostics)))
        tick(self, k, t, cmds)

    OdometryTracker.on_telemetry, OdometryTracker.on_pose = tel, pose  # type: ignore[method-assign]
    MissionRecord.tick = rec  # type: ignore[method-assign]
    RunLogProcess.write = logged  # type: ignore[method-assign]
    try:
        with tempfile.TemporaryDirectory(prefix="daftc-bench-parts-") as tmp, open(os.devnull, "w") as null:
            saved, sys.stdout = sys.stdout, null
            try:
                host.cli.main(["demo", "--out", str(Path(tmp) / "out"), "--no-plots",
                               "--duration", repr(duration_s)])
            finally:
                sys.stdout = saved
    finally:
        OdometryTracker.on_telemetry, OdometryTracker.on_pose = on_tel, on_pose  # type: ignore[method-assign]
        MissionRecord.tick = tick  # type: ignore[method-assign]
        RunLogProcess.write = write  # type: ignore[method-assign]
    return got


def _odometry(got: dict[str, Any], fast: bool) -> tuple[float, list[Any]]:
    from host.runtime.odometry import OdometryTracker

    robots, cfg, r, L, window, scale = got["tracker"]
    odo = OdometryTracker(robots, cfg, r, L, clock_window=window, wheel_scale=scale)
    on_tel = odo.on_telemetry if fast else odo.on_telemetry_reference
    on_pose, taken = odo.on_pose, []
    c0 = time.thread_time()
    for kind, args in got["odometry"]:
        if kind == "t":
            on_tel(*args)
        else:
            on_pose(*args)
    cpu = time.thread_time() - c0
    for st in odo.state.values():
        taken.append([repr(vars(m)) for m in st.pending])
    return cpu, taken


def _formation(got: dict[str, Any], fast: bool) -> tuple[float, list[Any]]:
    from host.runtime.mission_record import formation_error, formation_error_reference

    f = formation_error if fast else formation_error_reference
    cases = []
    for _, _, _, diags in got["record"]:
        poses = {r: (float(d.diagnosis.pose[0]), float(d.diagnosis.pose[1])) for r, d in diags.items()}
        refs = {r: (float(d.status.reference.x), float(d.status.reference.y)) for r, d in diags.items()
                if d.status is not None and d.status.reference is not None}
        members = next((d.status.members for d in diags.values() if d.status is not None
                        and not d.status.excluded), ())
        cases.append((members, poses, refs))
    c0 = time.thread_time()
    out = [f(*case) for case in cases]
    return time.thread_time() - c0, [x.hex() for x in out]


def _quiet(run: Any, got: dict[str, Any], fast: bool) -> tuple[float, list[Any]]:
    """One replay with the cyclic garbage collector off (as the mission loop runs, after its
    gc.freeze: a collection of the other replays' garbage must not land in this one's figure)."""
    gc.collect()
    gc.disable()
    try:
        return run(got, fast)  # type: ignore[no-any-return]
    finally:
        gc.enable()


def _finish(got: dict[str, Any], fast: bool) -> tuple[float, list[Any]]:
    """The log writer's figures' data fed with the demo's records (as _Kept feeds it: compacted every
    _COMPACT_EVERY_RECORDS records when fast, never when plain); the CPU of finish() alone, what the
    figures wait for after the mission."""
    from host.plots_data import FigureData
    from host.runtime.runlog_process import _COMPACT_EVERY_RECORDS

    data = FigureData()
    compact_cpu = 0.0
    for i, (topic, ns, rec) in enumerate(got["log"], 1):
        data.add(topic, ns / 1e9, rec)
        if fast and i % _COMPACT_EVERY_RECORDS == 0:
            c0 = time.thread_time()
            data.compact()
            compact_cpu += time.thread_time() - c0
    if fast:
        got.setdefault("compact_cpu", []).append(compact_cpu)
    c0 = time.thread_time()
    data.finish()
    cpu = time.thread_time() - c0
    arrays = [a.tobytes() for g in (*data.est.values(), *data.meas.values(), data.team) for a in g.values()]
    arrays += [a.tobytes() for s in data.consistency.values() for a in s.arrays()]
    return cpu, arrays


ROWS = {"odometry": _odometry, "formation_error": _formation, "figures_finish": _finish}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds of the demo (default 60)")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds per row (minimum reported)")
    ap.add_argument("--json", action="store_true", help="the same figures as one JSON object")
    args = ap.parse_args(argv)
    ref_before = reference_workload(repeats=3)
    got = capture(args.duration)
    rows: dict[str, dict[str, Any]] = {}
    for name, run in ROWS.items():
        plain_s, fast_s = [], []
        for _ in range(args.rounds):
            cpu_p, out_p = _quiet(run, got, False)
            cpu_f, out_f = _quiet(run, got, True)
            if out_p != out_f:
                raise SystemExit(f"bench/demo_parts.py: {name}: the fast path's results differ from "
                                 "the plain one's")
            plain_s.append(cpu_p)
            fast_s.append(cpu_f)
        rows[name] = {"plain_cpu_s": min(plain_s), "fast_cpu_s": min(fast_s),
                      "saved_cpu_s": min(plain_s) - min(fast_s), "ratio": min(plain_s) / min(fast_s),
                      "calls": {"odometry": len(got["odometry"]),
                                "figures_finish": 1}.get(name, len(got["record"]))}
        if name == "figures_finish":  # what the compaction itself cost, in the writer during the mission
            rows[name]["compact_cpu_s"] = min(got["compact_cpu"])
    ref_after = reference_workload(repeats=3)
    out = {"duration_s": args.duration, "rounds": args.rounds, "rows": rows,
           "reference": {"before": ref_before, "after": ref_after},
           "load_average": os.getloadavg()[0] if hasattr(os, "getloadavg") else None}
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"mission bookkeeping, {args.duration:g} s demo, min of {args.rounds} interleaved rounds "
          "(thread CPU s)")
    print(f"{'part':<16} {'calls':>7} {'plain':>8} {'fast':>8} {'saved':>8} {'ratio':>6}")
    for name, r in rows.items():
        print(f"{name:<16} {r['calls']:>7} {r['plain_cpu_s']:>8.3f} {r['fast_cpu_s']:>8.3f} "
              f"{r['saved_cpu_s']:>8.3f} {r['ratio']:>5.2f}x")
    print(f"(the same results checked in every round; figures_finish's compaction, done by the log writer "
          f"while the mission runs: {rows['figures_finish']['compact_cpu_s']:.3f} s)")
    print(f"reference workload: {ref_before['reference_ms']:.0f} ms before, "
          f"{ref_after['reference_ms']:.0f} ms after (bench/reference.py)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
