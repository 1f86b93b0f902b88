"""Where a module's mutation run spends its time, from one stats run (no mutant is run).

    python bench/mutation_cost.py --modules host/estimation,host/control,host/team
    python bench/mutation_cost.py --modules host/team --json

For each module of bench/mutation.py's table: copy the tree, write the mutants, run mutmut's stats
run (every targeted test once, recording which test executes which function, and here each test's
CPU seconds), then for every mutant the tests mutmut would run for it.  Reported per module:

* ``worst_cpu_s``: the CPU of every mutant's tests summed (what the run costs if every mutant
  survives: a survivor runs all the tests of its function);
* ``best_cpu_s``: each mutant's cheapest test only (every mutant killed by its fastest test);
* ``tests``: the tests ranked by their share of ``worst_cpu_s`` (CPU of one run x mutants that
  run it) -- the slow tests that every mutant of a hot function pays for;
* ``functions``: the functions ranked the same way (mutants x their tests' CPU).

These are test-body figures: mutmut also pays a fork and a pytest start per mutant (measured by
bench/mutation.py's ``cpu_per_mutant``).  The table ends with the fixed reference workload
(bench/reference.py) of the same run.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench.mutation import MODULES, Module, _copy_tree, _meta, _mutmut, _setup_cfg, line_coverage  # noqa: E402
from bench.reference import reference_workload  # noqa: E402


def _mangled(mutant: str) -> str:
    return mutant.partition("__mutmut_")[0]


def module_cost(mod: Module, *, top: int = 12, timeout_s: float = 3600.0, by_line: bool = True
                ) -> dict[str, Any]:
    """One module's stats run and the cost of its mutants' test selections (see the module doc)."""
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="daftc-mutcost-") as tmp:
        work = Path(tmp)
        _copy_tree(work)
        (work / "setup.cfg").write_text(_setup_cfg(mod))
        _mutmut(work, "generate", "2", timeout=timeout_s)
        names = sorted(_meta(work, mod.sources))
        t_gen = time.perf_counter() - t0
        lines, err = line_coverage(work, mod, timeout=timeout_s) if by_line else (None, "")
        env = {"DAFTC_MUT_LINES": str(lines)} if lines is not None else {}
        proc = _mutmut(work, "stats", timeout=timeout_s, env_extra=env)
        note_path = work / "mutants" / "daftc-stats-cpu.json"
        if not note_path.exists():
            tail = f"{proc.stdout[-600:]} {proc.stderr[-600:]}"
            return {"error": f"stats run failed (exit {proc.returncode}): {tail}"}
        note = json.loads(note_path.read_text())
        stats = json.loads((work / "mutants" / "mutmut-stats.json").read_text())
    cpu: dict[str, float] = note["cpu_by_test"]
    by_fn: dict[str, list[str]] = stats["tests_by_mangled_function_name"]
    worst = best = 0.0
    no_tests = 0
    test_share: dict[str, float] = defaultdict(float)
    test_mutants: dict[str, int] = defaultdict(int)
    fn_share: dict[str, float] = defaultdict(float)
    fn_mutants: dict[str, int] = defaultdict(int)
    for name in names:
        fn = _mangled(name)
        tests = by_fn.get(fn, [])
        if not tests:
            no_tests += 1
            continue
        costs = [cpu.get(t, 0.0) for t in tests]
        worst += sum(costs)
        best += min(costs)
        fn_share[fn] += sum(costs)
        fn_mutants[fn] += 1
        for t, c in zip(tests, costs, strict=True):
            test_share[t] += c
            test_mutants[t] += 1
    keys = ("function_tests_s", "line_tests_s", "narrowed", "kept", "no_tests_by_line")
    selection = {k: note[k] for k in keys if k in note}
    if lines is None and by_line:
        selection["error"] = err
    return {
        "selection": selection,
        "mutants": len(names), "no_tests": no_tests, "tests_run": len(cpu),
        "stats_cpu_s": round(sum(cpu.values()), 1), "generate_wall_s": round(t_gen, 1),
        "setup_wall_s": round(time.perf_counter() - t0, 1),
        "worst_cpu_s": round(worst, 1), "best_cpu_s": round(best, 1),
        "worst_cpu_s_per_mutant": round(worst / max(len(names) - no_tests, 1), 3),
        "tests": [{"test": t, "cpu_s": round(cpu.get(t, 0.0), 3), "mutants": test_mutants[t],
                   "share_cpu_s": round(s, 1)}
                  for t, s in sorted(test_share.items(), key=lambda kv: -kv[1])[:top]],
        "functions": [{"function": f, "mutants": fn_mutants[f], "share_cpu_s": round(s, 1)}
                      for f, s in sorted(fn_share.items(), key=lambda kv: -kv[1])[:top]],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--modules", default="host/estimation,host/control,host/team",
                    help="comma-separated names from bench/mutation.py's table")
    ap.add_argument("--top", type=int, default=12, help="tests and functions listed per module")
    ap.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    ap.add_argument("--by-function", action="store_true",
                    help="no line-coverage run (mutmut's selection only)")
    args = ap.parse_args(argv)
    names = [n for n in args.modules.split(",") if n]
    unknown = [n for n in names if n not in MODULES]
    if unknown:
        ap.error(f"unknown module(s) {', '.join(unknown)}")
    ref = reference_workload()
    out: dict[str, Any] = {"modules": {}, "reference": ref}
    for n in names:
        print(f"[mutation_cost {time.strftime('%H:%M:%S')}] {n}", file=sys.stderr, flush=True)
        out["modules"][n] = module_cost(MODULES[n], top=args.top, by_line=not args.by_function)
    out["reference_after"] = reference_workload()
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    for n, m in out["modules"].items():
        if "error" in m:
            print(f"{n}: {m['error']}")
            continue
        print(f"\n{n}: {m['mutants']} mutants ({m['no_tests']} with no test), stats run"
              f" {m['stats_cpu_s']} CPU-s over {m['tests_run']} tests; mutants' tests if all survive"
              f" {m['worst_cpu_s']} CPU-s ({m['worst_cpu_s_per_mutant']} per mutant), if all die at"
              f" their cheapest {m['best_cpu_s']} CPU-s")
        sel = m["selection"]
        if "line_tests_s" in sel:
            print(f"  tests of every mutant if all survive: by function {sel['function_tests_s']:.0f} CPU-s,"
                  f" by the mutated statement's line coverage {sel['line_tests_s']:.0f} CPU-s"
                  f" ({sel['narrowed']} mutants narrowed, {sel['kept']} kept their function's tests,"
                  f" {sel['no_tests_by_line']} with no test executing their statement)")
        print(f"  {'test':100s} {'cpu s':>7s} {'mutants':>8s} {'share s':>8s}")
        for t in m["tests"]:
            print(f"  {t['test'][:100]:100s} {t['cpu_s']:7.2f} {t['mutants']:8d} {t['share_cpu_s']:8.0f}")
        print(f"  {'function':100s} {'':7s} {'mutants':>8s} {'share s':>8s}")
        for f in m["functions"]:
            print(f"  {f['function'][:100]:100s} {'':7s} {f['mutants']:8d} {f['share_cpu_s']:8.0f}")
    print(f"\nreference workload (bench/reference.py): {ref['reference_ms']:.1f} ms before, "
          f"{out['reference_after']['reference_ms']:.1f} ms after")
    return 0


if __name__ == "__main__":
    sys.exit(main())
