"""Measure QP solvers on the safety filter's own problems (docs/safety.md §4).

    python bench/safety_qp.py [--runs N] [--seed S] [--duration S] [--repeats R] [--json]

Flies N runs of bench/collisions.py's campaign (seeded) with the filter on and keeps every QP the
filter solved (host.control.safety_filter.SafetyFilter.qp_log: the nominal wheel speeds, the
barrier and arena rows, the envelope), then times each solver on all of them, R times, in the
same process: the closed form (host.control.safety_qp.solve_closed_form), DAQP, and quadprog and
OSQP when they are installed (they are not dependencies: ``pip install quadprog osqp`` to include
them).  Reports per solver the median and p99 time per QP in µs, how many problems it solved,
and its largest disagreement with the closed form (rad/s) and worst constraint violation.  The
fixed reference workload (bench/reference.py) is timed in the same run.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from bench.collisions_run import generate_runs, run_one  # noqa: E402
from bench.reference import reference_workload  # noqa: E402
from host.control.safety_qp import solve_closed_form, solve_daqp  # noqa: E402

Problem = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
Solver = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray | None]


def _quadprog() -> Solver | None:
    try:
        import quadprog
    except ImportError:
        return None

    def solve(x0: np.ndarray, G: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray
              ) -> np.ndarray | None:
        C = np.vstack([G, np.eye(2), -np.eye(2)]).T  # (2, m + 4): Cᵀ x ≥ bb
        bb = np.concatenate([b, lo, -hi])
        try:
            return quadprog.solve_qp(np.eye(2), np.asarray(x0, dtype=float), C, bb)[0]
        except ValueError:  # "constraints are inconsistent, no solution"
            return None

    return solve


def _osqp() -> Solver | None:
    try:
        import osqp
        from scipy import sparse
    except ImportError:
        return None

    def solve(x0: np.ndarray, G: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray
              ) -> np.ndarray | None:
        A = sparse.csc_matrix(np.vstack([G, np.eye(2)]))
        lb = np.concatenate([b, lo])
        ub = np.concatenate([np.full(len(b), np.inf), hi])
        m = osqp.OSQP()
        m.setup(P=sparse.csc_matrix(2.0 * np.eye(2)), q=-2.0 * np.asarray(x0, dtype=float), A=A, l=lb, u=ub,
                verbose=False, eps_abs=1e-9, eps_rel=1e-9, polishing=False)
        res = m.solve()
        return None if res.x is None or res.info.status_val not in (1, 2) else np.asarray(res.x)

    return solve


def violation(x: np.ndarray, p: Problem) -> float:
    _, G, b, lo, hi = p
    v = [float(np.max(b - G @ x, initial=0.0)), float(np.max(lo - x, initial=0.0)),
         float(np.max(x - hi, initial=0.0))]
    return max(v)


def measure(problems: list[Problem], solvers: dict[str, Solver], repeats: int) -> dict[str, Any]:
    ref = [solve_closed_form(*p) for p in problems]
    out: dict[str, Any] = {}
    for name, fn in solvers.items():
        times: list[float] = []
        sols: list[np.ndarray | None] = []
        for rep in range(repeats):
            for p in problems:
                t0 = time.perf_counter()
                x = fn(*p)
                times.append(time.perf_counter() - t0)
                if rep == 0:
                    sols.append(x)
        diff = [float(np.max(np.abs(x - r))) for x, r in zip(sols, ref, strict=True)
                if x is not None and r is not None]
        viol = [violation(x, p) for x, p in zip(sols, problems, strict=True) if x is not None]
        t = np.array(times) * 1e6
        out[name] = {"median_us": float(np.median(t)), "p99_us": float(np.percentile(t, 99)),
                     "solved": sum(x is not None for x in sols), "problems": len(problems),
                     "max_diff_vs_closed_form": max(diff, default=0.0),
                     "max_violation": max(viol, default=0.0)}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--duration", type=float, default=10.0, help="seconds per run")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if args.runs < 1 or args.repeats < 1:
        ap.error("--runs and --repeats must be >= 1")
    reference = reference_workload()
    problems: list[Problem] = []
    for draw in generate_runs(args.seed, args.runs, args.duration):
        res = run_one(draw, True, problems)
        if not res.ok:
            print(f"bench/safety_qp.py: {res.error}", file=sys.stderr)
            return 1
    solvers: dict[str, Solver] = {"closed_form": solve_closed_form, "daqp": solve_daqp}
    for name, make in (("quadprog", _quadprog), ("osqp", _osqp)):
        fn = make()
        if fn is not None:
            solvers[name] = fn
    results = measure(problems, solvers, args.repeats)
    sizes = [len(p[2]) for p in problems]
    out = {"benchmark": "safety_qp", "runs": args.runs, "seed": args.seed, "problems": len(problems),
           "rows_median": float(np.median(sizes)) if sizes else 0.0, "rows_max": max(sizes, default=0),
           "python": platform.python_version(), "numpy": np.__version__, "results": results, **reference}
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"safety-filter QPs: {len(problems)} problems from {args.runs} runs (seed {args.seed}), "
          f"{out['rows_median']:.0f} rows median, {out['rows_max']} max; {args.repeats} repeats")
    print(f"{'solver':>12} | {'median µs':>9} {'p99 µs':>8} | {'solved':>7} | "
          f"{'max |Δx|':>9} {'max viol.':>9}")
    for name, r in results.items():
        print(f"{name:>12} | {r['median_us']:>9.1f} {r['p99_us']:>8.1f} | {r['solved']:>7} | "
              f"{r['max_diff_vs_closed_form']:>9.2e} {r['max_violation']:>9.2e}")
    print(f"reference workload: {reference['reference_ms']:.1f} ms (min {reference['reference_min_ms']:.1f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
