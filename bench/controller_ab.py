"""A/B of the controller tick between two source trees, in ONE process, interleaved tick by tick.

    python bench/controller_ab.py TREE_A TREE_B [--sizes 4,16,64] [--ticks N] [--warmup W] [--safety] [--json]

TREE_A and TREE_B are checkouts of this repository (e.g. ``git worktree add /tmp/a COMMIT``); each
needs a bench/controller.py with ``Case`` (B's is used for A too if A's lacks it: copy it in).  Both
trees' packages are imported into this process one after the other (each tree's modules are kept
by the objects built from them), one :class:`bench.controller.Case` per size and tree is built, and
the cases run alternately, one tick each, so both versions see the same load: on a shared machine
this is the only comparison whose ratios mean something (separate processes meet different loads).
Reported per size: each tree's thread-CPU and wall median and p99 per tick and the estimator step,
and A / B.  The fixed reference workload (bench/reference.py) is timed before and after.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import gc  # noqa: E402
import importlib  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402
from types import ModuleType  # noqa: E402
from typing import Any  # noqa: E402

PACKAGES = ("host", "bench", "sim_robot", "protocol")
KEYS = ("tick_cpu_median_ms", "tick_cpu_p99_ms", "tick_median_ms", "tick_p99_ms", "estimator_median_ms")


def load_tree(tree: Path, sizes: list[int], agents: str, safety: bool = False
              ) -> tuple[ModuleType, dict[int, Any]]:
    """Import tree's bench.controller afresh and build its cases (lazy imports resolve now, inside
    this tree; one warm tick each)."""
    for name in [m for m in sys.modules if m.split(".")[0] in PACKAGES]:
        del sys.modules[name]
    sys.path.insert(0, str(tree))
    try:
        mod = importlib.import_module("bench.controller")
        if not str(mod.__file__).startswith(str(tree)):
            raise SystemExit(f"{tree}: imported {mod.__file__} instead (not a checkout of this repository?)")
        if not hasattr(mod, "Case"):
            raise SystemExit(f"{tree}/bench/controller.py has no Case: copy the newer bench/controller.py in")
        base = None
        if safety:  # the demo controller config with the safety filter on (bench/controller.py --safety)
            from dataclasses import replace
            base = mod.controller_config(None)
            base = replace(base, safety=replace(base.safety, enabled=True))
        cases = {n: mod.Case(n, "batched", agents=agents, base=base) for n in sizes}
        for case in cases.values():
            case.tick()
    finally:
        sys.path.remove(str(tree))
    return mod, cases


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tree_a", type=Path)
    ap.add_argument("tree_b", type=Path)
    ap.add_argument("--sizes", default="4,16,64")
    ap.add_argument("--ticks", type=int, default=1000)
    ap.add_argument("--warmup", type=int, default=100)
    ap.add_argument("--agents", choices=("auto", "batched", "per-agent"), default="auto")
    ap.add_argument("--safety", action="store_true", help="the safety filter on in both trees")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")]
    mod_a, cases_a = load_tree(args.tree_a.resolve(), sizes, args.agents, args.safety)
    _, cases_b = load_tree(args.tree_b.resolve(), sizes, args.agents, args.safety)
    ref_before = mod_a.reference_workload(repeats=3)
    results: dict[str, dict[str, Any]] = {}
    for n in sizes:
        a, b = cases_a[n], cases_b[n]
        gc.collect()
        gc.freeze()
        for _ in range(args.warmup + args.ticks):
            a.tick()
            b.tick()
        sa, sb = a.summary(args.warmup + 1), b.summary(args.warmup + 1)
        results[str(n)] = {"a": sa, "b": sb, "ratio_a_over_b": {k: sa[k] / sb[k] for k in KEYS}}
    ref_after = mod_a.reference_workload(repeats=3)
    out = {"benchmark": "controller_ab", "tree_a": str(args.tree_a), "tree_b": str(args.tree_b),
           "ticks": args.ticks, "warmup": args.warmup, "agents": args.agents, "safety": args.safety,
           "results": results,
           "reference": {"before": ref_before, "after": ref_after}}
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"controller tick A/B in one process, interleaved, {args.ticks} ticks after {args.warmup}, ms")
    print(f"A = {args.tree_a}, B = {args.tree_b}")
    print(f"{'robots':>6} | " + " | ".join(f"{k:>22}" for k in KEYS))
    for n, r in results.items():
        cells = [f"{r['a'][k]:7.3f} {r['b'][k]:7.3f} {r['ratio_a_over_b'][k]:5.2f}x" for k in KEYS]
        print(f"{n:>6} | " + " | ".join(f"{c:>22}" for c in cells))
    print("(each cell: A, B, A / B)")
    print(f"reference workload: {ref_before['reference_ms']:.0f} ms before, "
          f"{ref_after['reference_ms']:.0f} ms after (median of 3; bench/reference.py)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
