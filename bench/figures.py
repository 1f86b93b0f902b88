"""Benchmark drawing the figures of a run log (``daftc plot``, and the end of ``daftc demo``).

    python bench/figures.py [--log out/demo-partial_fault/log.mcap] [--repeats 3] [--json]

The log is a 60 s mission's (run ``daftc demo`` first; any daftc log works).  Measured, in wall
seconds (median of ``--repeats``; CPU seconds of this process beside where it is all in-process):

- import: a fresh interpreter importing the drawing modules (matplotlib, numpy, scipy.special),
  less the interpreter's own start;
- read: the log read (every CRC checked) into the figures' data, what ``daftc plot`` does first;
- from memory: the same data from the records already in memory (what the run log's writer does
  for ``daftc demo`` instead of reading the log back: host.plots.load_records);
- serial: every figure drawn and written in this process, one after the other (matplotlib imported);
- per figure: the same, figure by figure;
- pool: a pool of forked workers started, then every figure drawn by it (what ``daftc plot`` pays
  after the read), and the same pool used again (its workers exist).

The fixed reference workload (bench/reference.py) is timed in the same run.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.reference import reference_workload  # noqa: E402
from host.plots import FIGURES, FigurePool, draw_figure, load_records, plot_data, read_figure_data  # noqa: E402
from host.runtime.runlog import read_log  # noqa: E402


def _timed(fn: Callable[[], Any], repeats: int) -> tuple[float, float]:
    """(median wall s, median CPU s of this process) of ``fn`` over ``repeats`` calls."""
    walls, cpus = [], []
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    return statistics.median(walls), statistics.median(cpus)


def _import_s(repeats: int) -> float:
    def run(code: str) -> float:
        t = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)
        return time.perf_counter() - t

    base = statistics.median(run("pass") for _ in range(repeats))
    full = statistics.median(run("import host.plots_figures, host.plots_consistency") for _ in range(repeats))
    return max(0.0, full - base)


def measure(log: Path, repeats: int) -> dict[str, Any]:
    ref_before = reference_workload(repeats=3)
    out: dict[str, Any] = {"log": str(log), "repeats": repeats, "figures": list(FIGURES)}
    out["import_s"] = _import_s(repeats)
    out["read_s"], out["read_cpu_s"] = _timed(lambda: read_figure_data(log), repeats)
    records = list(read_log(log))
    ticks = sum(1 for topic, _, _ in records if topic == "/tick") or 1

    out["memory_s"], out["memory_cpu_s"] = _timed(lambda: load_records(log, records), repeats)
    out["ticks"] = ticks
    data = read_figure_data(log)
    with tempfile.TemporaryDirectory() as tmp:
        dest = Path(tmp)
        plot_data(data, dest, workers=0)  # warm-up: matplotlib's first use (fonts, caches)
        out["serial_s"], out["serial_cpu_s"] = _timed(lambda: plot_data(data, dest, workers=0), repeats)
        per = {}
        for name in FIGURES:
            per[name] = _timed(lambda name=name: draw_figure(name, data, dest), repeats)[0]
        out["per_figure_s"] = per

        def cold() -> None:
            with FigurePool() as pool:
                plot_data(data, dest, pool=pool)

        out["pool_cold_s"], _ = _timed(cold, repeats)
        with FigurePool() as pool:
            plot_data(data, dest, pool=pool)  # the workers exist and have drawn once
            out["pool_warm_s"], _ = _timed(lambda: plot_data(data, dest, pool=pool), repeats)
            out["workers"] = pool.workers
    out["reference"] = {"before": ref_before, "after": reference_workload(repeats=3)}
    out["python"] = platform.python_version()
    out["machine"] = platform.machine()
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--log", type=Path, default=ROOT / "out" / "demo-partial_fault" / "log.mcap")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", action="store_true", help="the same figures as one JSON object")
    args = ap.parse_args(argv)
    if not args.log.is_file():
        print(f"bench/figures.py: {args.log}: no such log; run `daftc demo` first or pass --log",
              file=sys.stderr)
        return 2
    out = measure(args.log, max(1, args.repeats))
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    print(f"figures of {args.log} ({out['ticks']} ticks), median of {out['repeats']}, wall s")
    rows = [("import drawing modules (fresh interpreter)", out["import_s"], None),
            ("read the log into the figures' data", out["read_s"], out["read_cpu_s"]),
            ("the same from records in memory (log writer)", out["memory_s"], out["memory_cpu_s"]),
            ("draw all, serial in this process", out["serial_s"], out["serial_cpu_s"]),
            (f"draw all, pool of {out['workers']} started (daftc plot)", out["pool_cold_s"], None),
            (f"draw all, pool of {out['workers']} used again", out["pool_warm_s"], None)]
    print(f"{'step':<48} {'wall s':>8} {'cpu s':>8}")
    for label, wall, cpu in rows:
        print(f"{label:<48} {wall:>8.2f} {'' if cpu is None else f'{cpu:.2f}':>8}")
    print("per figure (serial): " + ", ".join(f"{k} {v:.2f}" for k, v in out["per_figure_s"].items()))
    ref = out["reference"]
    print(f"reference workload: {ref['before']['reference_ms']:.0f} ms before, "
          f"{ref['after']['reference_ms']:.0f} ms after (median of {ref['before']['repeats']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
