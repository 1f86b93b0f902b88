"""Mutation testing of daftc's core: how many realistic bugs do the tests catch?

    python bench/mutation.py --quick            # seeded sample of each module's mutants (a 10-min budget)
    python bench/mutation.py                    # every mutant (the issue-20 target: <= 60 min on 2 cores)
    python bench/mutation.py --modules protocol/stream,host/runtime/input_gate --json

The tool is mutmut (pinned in pyproject.toml's ``mutation`` extra; docs/testing.md says why it and
not cosmic-ray).  Each core module in :data:`MODULES` is mutated in its own scratch copy of the
repository (never in the work tree) and run against its OWN targeted tests only; within those,
mutmut runs for each mutant only the tests that executed the mutated function.  A mutant counts as
killed when a test failed or timed out; a survivor (tests passed) and a mutant no targeted test
executes ("no tests") count against the score.  ``--quick`` keeps ``--sample`` mutants per module,
drawn with ``--seed`` (the same sample on every run of the same sources).

The firmware's C++ logic has its own driver (the bench.mutation_firmware module, when present): its modules
join the table and the overall score.

Output: a table (module, mutants, killed, score, seconds), the survivors as file:line with the
diff, and the fixed reference workload (bench/reference.py) timed in the same run.  ``--json``
prints the same figures as one object::

    {"modules": {"<name>": {"mutants", "killed", "score", "seconds"}}, "overall_score",
     "survivors": [{"file", "line", "diff", "mutant"}], "quick", "seed", "tool", "reference"}
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import importlib
import json
import os
import random
import re
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench.reference import reference_workload  # noqa: E402

TOOL = "mutmut"
TOOL_VERSION = "3.8.1"


@dataclass(frozen=True)
class Module:
    """A core module: the sources mutated and the test files that target them."""

    sources: tuple[str, ...]
    tests: tuple[str, ...]
    #: test ids left out of the module's run (pytest --deselect), each for a stated reason
    deselect: tuple[str, ...] = ()


#: test_batch_equivalence.py's 2400-tick, 6-robot mission (compiled and numpy law: 10-12 CPU-s each
#: under mutmut's trampolines, paid by every surviving mutant of host/control and host/team): the
#: mutation runs take tests/controller/test_mut_team_mission.py's 900-tick, 4-robot version of it
#: (the same comparison and kinds of events) instead; the long one stays in the suite
_LONG_MISSION = ("tests/controller/test_batch_equivalence.py::"
                 "test_a_mission_with_faults_exclusion_readmission_unreachable_hold_and_loss_is_bit_identical")
#: ... and, for host/control only, the short one's compiled-law run: both runs compare the per-agent
#: Python reference with the batched agents, so a mutant of host/control's scalar or numpy law
#: shows in the numpy-law run; host/team keeps it (its compiled-law glue is run only there)
_SHORT_COMPILED = ("tests/controller/test_mut_team_mission.py::"
                   "test_a_short_mission_with_every_event_is_bit_identical[compiled]")

#: core module -> (sources, its own targeted tests).  Keep the tests to those that exercise the
#: module directly: the full run must fit in 60 min on 2 cores.
MODULES: dict[str, Module] = {
    "protocol/framing": Module(("protocol/framing.py",),
                               ("tests/protocol/test_framing.py", "tests/protocol/test_vectors.py",
                                "tests/protocol/test_codec_rules.py")),
    "protocol/stream": Module(("protocol/stream.py",),
                              ("tests/protocol/test_properties.py", "tests/protocol/test_vectors.py",
                               "tests/protocol/test_framing.py", "tests/protocol/test_versions.py",
                               "tests/protocol/test_stream_bounds.py",
                               "tests/protocol/test_stream_error_reports.py")),
    "protocol/codec": Module(("protocol/codec.py",),
                             ("tests/protocol/test_messages.py", "tests/protocol/test_vectors.py",
                              "tests/protocol/test_framing.py", "tests/protocol/test_codec_rules.py",
                              "tests/protocol/test_codec_error_texts.py")),
    "host/estimation": Module(
        ("host/estimation/bank.py", "host/estimation/estimator.py", "host/estimation/fusion.py",
         "host/estimation/hypothesis.py", "host/estimation/latency.py", "host/estimation/link.py",
         "host/estimation/noise.py", "host/estimation/process_model.py", "host/estimation/severity.py"),
        ("tests/controller/test_estimator.py", "tests/controller/test_ekf_step.py",
         "tests/controller/test_bank_equivalence.py", "tests/controller/test_fusion.py",
         "tests/controller/test_hypothesis_test.py", "tests/controller/test_noise.py",
         "tests/controller/test_latency.py", "tests/controller/test_input_uncertainty.py",
         "tests/controller/test_estimator_rules.py", "tests/controller/test_est_kernel.py",
         "tests/controller/test_mut_estimator_reference.py", "tests/controller/test_mut_estimation_rules.py"),
        # the batched-vs-filterpy long run is 60 s of the module's 95 s; its "all" variant (11 s)
        # runs every code path the other three do (pose, wheels, gaps, faults).  test_est_kernel.py
        # (the compiled step against the numpy reference, which only such tests run): its 23 s
        # mission is replaced by test_mut_estimator_reference.py's short runs of three
        # configurations; the planted-kernel and no-compiler tests compile C (est_kernel.c's, not
        # the Python sources'), the self-check test re-runs the load-time check three times
        deselect=(*(f"tests/controller/test_bank_equivalence.py::"
                    f"test_batched_matches_filterpy_over_a_long_run_with_faults_and_gaps[{v}]"
                    for v in ("pose", "pose+wheels", "no-pose")),
                  "tests/controller/test_est_kernel.py::test_the_papers_mission_gives_the_same_estimates_numpy_and_compiled",
                  "tests/controller/test_est_kernel.py::test_the_self_check_catches_a_kernel_that_computes_something_else",
                  "tests/controller/test_est_kernel.py::test_the_twin_check_catches_a_twin_that_computes_something_else",
                  "tests/controller/test_est_kernel.py::test_no_compiler_gives_no_library",
                  "tests/controller/test_est_kernel.py::test_the_self_check_passes_and_runs_the_kernel")),
    "host/control": Module(
        ("host/control/smc.py", "host/control/batch.py", "host/control/motor_model.py",
         "host/control/tracker.py", "host/control/formation.py", "host/control/trajectory.py",
         "host/control/dynamics.py"),
        ("tests/controller/test_motor_and_smc.py", "tests/controller/test_smc_rules.py",
         "tests/controller/test_reference.py", "tests/controller/test_batch_equivalence.py",
         "tests/controller/test_mut_control_rows.py", "tests/controller/test_mut_team_mission.py"),
        deselect=(_LONG_MISSION, _SHORT_COMPILED)),
    "host/team": Module(
        ("host/team/agent.py", "host/team/batch.py", "host/team/controller.py", "host/team/bus.py",
         "host/team/graph.py", "host/team/health.py", "host/team/rebase.py"),
        ("tests/controller/test_team_logic.py", "tests/controller/test_controller_api.py",
         "tests/controller/test_batch_equivalence.py", "tests/controller/test_twin_modes_exact.py",
         "tests/controller/test_team_rules.py", "tests/controller/test_mut_team_mission.py",
         "tests/controller/test_mut_team_rules.py", "tests/controller/test_tick_plumbing.py",
         "tests/controller/test_tick_glue.py", "tests/team_bus/test_bus_contract.py"),
        # test_tick_glue.py's 9-robot case repeats the 4-robot one's hostile arrivals on a bigger team
        # (the short mission's compiled-law case is kept here: it alone kills mutants of the batch's
        # compiled-law glue, e.g. batch.py's status rows built from the kernel's output)
        deselect=(_LONG_MISSION,
                  "tests/controller/test_tick_glue.py::test_fast_glue_equals_the_plain_reference_on_hostile_arrivals[9-auto]")),
    "host/runtime/input_gate": Module(
        ("host/runtime/input_gate.py",),
        ("tests/runtime/test_input_gate.py", "tests/runtime/test_applied_duty.py",
         "tests/runtime/test_input_gate_counts.py")),
    "host/runtime/odometry": Module(
        ("host/runtime/odometry.py",),
        ("tests/runtime/test_odometry.py", "tests/runtime/test_odometry_clock.py",
         "tests/runtime/test_odometry_pose.py", "tests/runtime/test_odometry_with_pose.py",
         "tests/runtime/test_odometry_dead_reckoning.py")),
    "host/runtime/loop": Module(("host/runtime/loop.py",),
                                ("tests/runtime/test_loop.py", "tests/runtime/test_loop_report.py")),
    "host/link/session": Module(("host/link/session.py",),
                                ("tests/link/test_session.py", "tests/link/test_session_v2.py",
                                 "tests/link/test_session_rules.py")),
    "sim_robot/faults": Module(("sim_robot/faults.py",),
                               ("tests/sim_robot/test_sim_faults.py", "tests/sim_robot/test_fault_rules.py",
                                "tests/sim_robot/test_fault_schedule_edges.py")),
    "sim_robot/radio": Module(("sim_robot/radio.py",),
                              ("tests/sim_robot/test_sim_radio.py", "tests/sim_robot/test_radio_rules.py",
                               "tests/sim_robot/test_radio_exchange_rules.py")),
    "sim_robot/physics": Module(
        ("sim_robot/physics.py",),
        ("tests/sim_robot/test_sim_physics.py", "tests/sim_robot/test_physics_paths_agree.py",
         "tests/sim_robot/test_sim_kernel.py"),
        # builds the C kernel with a broken compiler (7 s): sim_robot/kernel.py's, not physics.py's
        deselect=("tests/sim_robot/test_sim_kernel.py::test_a_failed_build_leaves_nothing_behind",)),
}

#: mutmut exit codes (mutmut.stats.status_by_exit_code) that count as killed: a test failed (1, 3),
#: a timeout (36, SIGXCPU -24/24/152, 255), the type check (37), or the tests' process crashed
#: (-11 SIGSEGV: a mutant that feeds the compiled kernels a bad value; -9: mutmut's own kill past
#: its CPU limit -- this bench's budget stop kills mutmut itself, which then records nothing)
KILLED = {1, 3, 36, -24, 24, 152, 255, 37, -11, -9}
DEFAULT_SAMPLE = 12
#: the part of the run's time budget left for the C++ driver (bench.mutation_firmware), which runs
#: after the Python modules and samples a fixed number of mutants (its QUICK_PER_MODULE)
FIRMWARE_SHARE = 0.25
_IGNORE = shutil.ignore_patterns(".venv", ".git", "__pycache__", "mutants", "out", ".pytest_cache", "*.pyc")


@dataclass
class ModuleResult:
    mutants: int = 0
    killed: int = 0
    seconds: float = 0.0
    survivors: list[dict[str, Any]] = field(default_factory=list)
    error: str | None = None
    #: mutants of the module (the sample is drawn from these)
    generated: int = 0
    #: copy, generation and the stats run (every targeted test once): paid once per module
    setup_seconds: float = 0.0
    #: from the first verdict to the last
    mutant_seconds: float = 0.0
    #: CPU seconds (user + system, every process of the module's run): before the first mutant
    #: (copy excluded: generation + the stats run) and of the mutants themselves
    setup_cpu_s: float = 0.0
    mutant_cpu_s: float = 0.0
    #: the test selection: stats-run CPU of the tests every chosen mutant would run, selected by
    #: function (mutmut's) and by the mutated statement's line coverage (this bench's)
    selection: dict[str, Any] = field(default_factory=dict)

    @property
    def cpu_per_mutant(self) -> float | None:
        return None if self.mutants == 0 else self.mutant_cpu_s / self.mutants

    @property
    def projected_full_cpu_s(self) -> float | None:
        """CPU of the module's full run at this run's CPU per mutant: setup + generated x rate."""
        rate = self.cpu_per_mutant
        return None if rate is None else self.setup_cpu_s + self.generated * rate

    @property
    def seconds_per_mutant(self) -> float | None:
        return None if self.mutants <= 1 else self.mutant_seconds / (self.mutants - 1)

    @property
    def projected_full_s(self) -> float | None:
        """What every mutant of the module would cost at this run's rate (setup + generated x rate)."""
        spm = self.seconds_per_mutant
        return None if spm is None else self.setup_seconds + self.generated * spm

    @property
    def score(self) -> float | None:
        return None if self.mutants == 0 else self.killed / self.mutants


def _copy_tree(dest: Path) -> None:
    """The repository's files (timestamps kept, so the native library is not rebuilt) into dest."""
    for entry in ROOT.iterdir():
        if entry.name in {".venv", ".git", "mutants", "out"} or entry.name.startswith(".pytest"):
            continue
        if entry.is_dir():
            shutil.copytree(entry, dest / entry.name, ignore=_IGNORE, copy_function=shutil.copy2)
        else:
            shutil.copy2(entry, dest / entry.name)


def _setup_cfg(mod: Module) -> str:
    tops = sorted({s.split("/")[0] for s in mod.sources})
    skip = {".venv", ".git", "mutants", "out"}
    others = sorted({p.name for p in ROOT.iterdir() if p.name not in tops} - skip)
    tests = [t for t in mod.tests if (ROOT / t).exists()]
    lines = ["[mutmut]", "source_paths=" + "\n    ".join(tops), "only_mutate=" + "\n    ".join(mod.sources),
             "pytest_add_cli_args_test_selection=" + "\n    ".join(tests),
             "pytest_add_cli_args=\n    -p\n    no:cacheprovider"
             + "".join(f"\n    --deselect\n    {d}" for d in mod.deselect),
             "also_copy=" + "\n    ".join(o for o in others if not o.startswith(".")),
             "use_git_change_detection=false", ""]
    return "\n".join(lines)


#: How bench/mutation.py drives mutmut (run as ``python -c _DRIVER MODE ARGS...`` in the scratch copy).
#: ``generate``: only write the mutants (no test runs), so the sample can be drawn from their names.
#: ``run``: mutmut's own ``run`` with two changes that make a module's run one pass of its tests:
#: (1) its "clean tests" pass is skipped -- the stats run just before ran every targeted test
#: unmutated and stops the run if one fails, so it proved the same thing; (2) each mutant's tests
#: run fastest first (by the stats run's durations), so a killed mutant stops (pytest -x) at its
#: cheapest failing test instead of wherever a set's order put it.  The forced-fail check (every
#: test must fail with the trampolines set to "fail") is kept.
_DRIVER = """
import ast
import json
import os
import sys
import time
import mutmut.__main__ as mm
from mutmut.runners.harness import PytestRunner
from mutmut.state import state

mode, args = sys.argv[1], sys.argv[2:]
if mode == "generate":
    os.makedirs("mutants", exist_ok=True)
    mm.set_mutant_under_test("mutant_generation")
    mm.copy_src_dir()
    mm.copy_also_copy_files()
    mm.setup_source_paths()
    mm.create_mutants(int(args[0]))
    sys.exit(0)


class _CpuPerTest:
    # CPU seconds (process time: setup + call + teardown) of each test of the stats run

    def __init__(self):
        self.cpu, self._t0 = {}, {}

    def pytest_runtest_logstart(self, nodeid, location):
        self._t0[nodeid] = time.process_time()

    def pytest_runtest_logfinish(self, nodeid, location):
        t0 = self._t0.pop(nodeid, None)
        if t0 is not None:
            key = nodeid.removeprefix("mutants/")
            self.cpu[key] = self.cpu.get(key, 0.0) + time.process_time() - t0


_CPU = _CpuPerTest()


class _FastestFirst:
    def pytest_collection_modifyitems(self, items):
        durations = state().duration_by_test
        items.sort(key=lambda item: durations.get(item.nodeid, 0.0))


_execute = PytestRunner.execute_pytest


def _execute_fastest_first(self, params, **kwargs):
    extra = [_CPU] if os.environ.get("MUTANT_UNDER_TEST") == "stats" else [_FastestFirst()]
    kwargs["plugins"] = [*kwargs.get("plugins", []), *extra]
    return _execute(self, params, **kwargs)


_collect = mm.collect_or_load_stats
_fn_key = mm.mangled_name_from_mutant_name


_DEFS = (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)


def _statement_lines(tree):
    # line -> (first, last, is_def) of the innermost statement holding it (a compound statement:
    # its header only, up to its body); parents are visited first, so the innermost writes last
    out = {}

    def visit(node):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.stmt):
                body = [b for f in ("body", "orelse", "finalbody", "handlers") for b in getattr(child, f, [])
                        if isinstance(b, ast.AST) and hasattr(b, "lineno")]
                end = max(min([b.lineno for b in body], default=child.end_lineno + 1) - 1, child.lineno)
                for n in range(child.lineno, end + 1):
                    out[n] = (child.lineno, end, isinstance(child, _DEFS))
            visit(child)

    visit(tree)
    return out


def _mutant_line(spans, src_text, tree_fns, name):
    # the original line of a mutant's first changed line, from mutmut's span index (no parsing)
    orig_name = _fn_key(name).rpartition(".")[2] + "__mutmut_orig"
    generated = name.rpartition(".")[2]
    try:
        a, b = spans.read_function_sources([orig_name, generated])
    except (KeyError, ValueError):
        return None
    fn = _fn_key(name).rpartition(".")[2].split("ǁ")[-1].removeprefix("x_")
    a = a.replace(orig_name, fn).splitlines()
    b = b.replace(generated, fn).splitlines()
    i = next((k for k, (x, y) in enumerate(zip(a, b)) if x != y), min(len(a), len(b)))
    d = next((k for k, x in enumerate(a) if x.lstrip().startswith(("def ", "async def "))), None)
    cls = _fn_key(name).rpartition(".")[2].split("ǁ")[1] if "ǁ" in name else None
    start = tree_fns.get((cls, fn))
    if d is None or start is None or i < d:
        return None
    return start + (i - d)


def _select_by_line(names):
    # each mutant's tests: those of its function (mutmut's stats run) that also executed the mutated
    # statement (the coverage run); a mutant whose statement cannot be found keeps its function's
    lines_path = os.environ.get("DAFTC_MUT_LINES")
    if not lines_path or not os.path.exists(lines_path):
        return None
    from mutmut.mutation.data import MutantLineSpans
    lines = json.load(open(lines_path))["lines"]
    by_fn = state().tests_by_mangled_function_name
    per_mutant, narrowed, kept = {}, 0, 0
    cache = {}
    for name, src in names:
        if src not in cache:
            text = open(src).read()
            tree = ast.parse(text)
            fns = {}
            for node in tree.body:
                if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                    fns[(None, node.name)] = node.lineno
                elif isinstance(node, ast.ClassDef):
                    for m in node.body:
                        if isinstance(m, ast.FunctionDef | ast.AsyncFunctionDef):
                            fns[(node.name, m.name)] = m.lineno
            cache[src] = (MutantLineSpans.load(src), text, fns, _statement_lines(tree), lines.get(src, {}))
        spans, text, fns, stmt, cov_lines = cache[src]
        tests = set(by_fn.get(_fn_key(name), set()))
        line = None if spans is None else _mutant_line(spans, text, fns, name)
        span = stmt.get(line) if line is not None else None
        if span is not None and not span[2]:
            hit = set()
            for n in range(span[0], span[1] + 1):
                hit.update(cov_lines.get(str(n), ()))
            tests &= hit
            narrowed += 1
        else:
            kept += 1
        per_mutant[name] = tests
    return per_mutant, narrowed, kept


def _collect_and_note(*a, **k):
    # the stats run's end: this process's CPU so far (the bench subtracts it from the whole run's
    # to get the mutants' CPU) and every test's CPU; mode "stats" stops here (bench/mutation_cost.py)
    _collect(*a, **k)
    t = os.times()
    note = {"cpu_s": t.user + t.system + t.children_user + t.children_system, "time": time.time(),
            "cpu_by_test": _CPU.cpu}
    names = []
    for root, _, files in os.walk("mutants"):
        for f in files:
            if f.endswith(".py.meta"):
                meta = os.path.join(root, f)
                src = os.path.relpath(meta, "mutants")[: -len(".meta")]
                names += [(n, src) for n in json.load(open(meta))["exit_code_by_key"]]
    if args and mode == "run":
        wanted = set(args)
        names = [(n, src) for n, src in names if n in wanted]
    picked = _select_by_line(names)
    cost = _CPU.cpu or state().duration_by_test
    fn_tests = state().tests_by_mangled_function_name
    note["mutants"] = len(names)
    note["function_tests_s"] = sum(cost.get(x, 0.0) for n, _ in names for x in fn_tests.get(_fn_key(n), ()))
    if picked is not None:
        per_mutant, narrowed, kept = picked
        note.update(narrowed=narrowed, kept=kept,
                    line_tests_s=sum(cost.get(x, 0.0) for tests in per_mutant.values() for x in tests),
                    no_tests_by_line=sum(1 for tests in per_mutant.values() if not tests))
        for n, tests in per_mutant.items():
            state().tests_by_mangled_function_name[n] = tests
        mm.mangled_name_from_mutant_name = lambda n: n if n in per_mutant else _fn_key(n)
    with open(os.path.join("mutants", "daftc-stats-cpu.json"), "w") as f:
        json.dump(note, f)
    if mode == "stats":
        sys.exit(0)


mm.collect_or_load_stats = _collect_and_note


PytestRunner.execute_pytest = _execute_fastest_first
_get_runner = mm.get_mutant_runner


def _runner_without_clean_pass(*a, **k):
    runner = _get_runner(*a, **k)
    runner.run_clean_tests = lambda tests: 0
    return runner


mm.get_mutant_runner = _runner_without_clean_pass
mm.cli(["run", *args])  # mode "run" or "stats" (stats: the same run, stopped after the stats)
"""


def _mutmut(cwd: Path, mode: str, *args: str, timeout: float,
            poll: Callable[[], None] | None = None, script: str = _DRIVER,
            env_extra: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    """Run the driver (or ``script``) in ``cwd``; ``poll`` is called every few seconds while it runs."""
    cmd = [sys.executable, "-c", script, mode, *args]
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1", **(env_extra or {})}
    t0 = time.perf_counter()
    # its own process group: on a timeout, mutmut's forked workers go with it
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err, \
            subprocess.Popen(cmd, cwd=cwd, stdout=out, stderr=err, text=True, env=env,
                             start_new_session=True) as proc:
        code: int | None = None
        while code is None:
            try:
                code = proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                if time.perf_counter() - t0 > timeout:
                    with contextlib.suppress(ProcessLookupError):
                        os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait()
                    code = -9
                elif poll is not None:
                    try:
                        poll()
                    except Exception as exc:  # progress only: never stop the run for it
                        poll = None
                        stderr_note = f"(progress polling stopped: {exc!r})"
                        print(stderr_note, file=sys.stderr, flush=True)
        out.seek(0)
        err.seek(0)
        stdout, stderr = out.read(), err.read()
    if code == -9:
        stderr += f"\n(stopped after {timeout:.0f} s)"
    return subprocess.CompletedProcess(cmd, code, stdout, stderr)


def _children_cpu() -> float:
    """User + system CPU seconds of every finished child process (and theirs) so far."""
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def line_coverage(work: Path, mod: Module, timeout: float) -> tuple[Path | None, str]:
    """Run the module's tests once under coverage.py in ``work`` (unmutated): lines -> tests.

    Returns the JSON file's path (None if the run failed) and an error text."""
    out = work / "daftc-lines.json"
    tests = [t for t in mod.tests if (ROOT / t).exists()]
    args = ["-p", "no:cacheprovider", *tests, *(x for d in mod.deselect for x in ("--deselect", d))]
    proc = _mutmut(work, str(out), json.dumps(list(mod.sources)), *args, timeout=timeout, script=_COVER)
    if not out.exists():
        tail = f"{proc.stdout[-300:]} {proc.stderr[-300:]}"
        return None, f"coverage run failed (exit {proc.returncode}): {tail}"
    code = json.loads(out.read_text())["exit"]
    if code != 0:  # a failing test: the stats run stops the module anyway; select by function then
        return None, f"coverage run's tests exited {code}"
    return out, ""


def _meta(cwd: Path, sources: tuple[str, ...]) -> dict[str, tuple[str, int | None]]:
    """mutant name -> (source file, exit code or None) from mutmut's .meta files."""
    out: dict[str, tuple[str, int | None]] = {}
    for src in sources:
        meta = cwd / "mutants" / (src + ".meta")
        for attempt in range(20):  # mutmut rewrites the file after every verdict: a read may see half
            if not meta.exists():
                break
            try:
                codes = json.loads(meta.read_text())["exit_code_by_key"]
            except (json.JSONDecodeError, KeyError, OSError):
                time.sleep(0.05 * (attempt + 1))
                continue
            for name, code in codes.items():
                out[name] = (src, code)
            break
    return out


#: Line coverage per test (run as ``python -c _COVER OUT SOURCES_JSON PYTEST_ARGS...`` in the scratch
#: copy, on the unmutated sources): for every line of the module's sources, the pytest node ids
#: whose setup, call or teardown executed it.  coverage.py (a dependency of mutmut) records each
#: test in its own context; only the module's own files are traced.
_COVER = """
import json, os, sys
import coverage
import pytest

out, sources, args = sys.argv[1], json.loads(sys.argv[2]), sys.argv[3:]
cov = coverage.Coverage(data_file=None, include=[os.path.abspath(s) for s in sources], branch=False)


class _PerTest:
    def pytest_runtest_logstart(self, nodeid, location):
        cov.switch_context(nodeid)

    def pytest_runtest_logfinish(self, nodeid, location):
        cov.switch_context("")


cov.start()
code = pytest.main(["-q", "-p", "no:randomly", *args], plugins=[_PerTest()])
cov.stop()
data = cov.get_data()
lines = {}
for path in data.measured_files():
    rel = next((s for s in sources if path == os.path.abspath(s)), None)
    if rel is None:
        continue
    by_line = data.contexts_by_lineno(path)
    lines[rel] = {str(n): sorted(c for c in ctx if c) for n, ctx in by_line.items()}
with open(out, "w") as f:
    json.dump({"exit": int(code), "lines": lines}, f)
"""


#: Each survivor's diff and its line in the original file (the driver's own mapping: mutmut's
#: diff of a function includes the comment lines above it, so its hunk offsets are not the file's)
_DIFF_SCRIPT = """
import ast, json, sys
from mutmut.mutation.data import MutantLineSpans
from mutmut.mutation.diff_apply import get_diff_for_mutant
from mutmut.utils.format_utils import mangled_name_from_mutant_name as _fn_key
""" + _DRIVER[_DRIVER.index("_DEFS = ("):_DRIVER.index("def _select_by_line")] + """
out = {}
files = {}
for name, path in json.loads(sys.stdin.read()):
    try:
        diff = get_diff_for_mutant(name, path=path)
    except Exception as exc:  # a diff we cannot render is reported, not fatal
        diff = f"(no diff: {exc})"
    try:
        if path not in files:
            text = open(path).read()
            fns = {}
            for node in ast.parse(text).body:
                if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                    fns[(None, node.name)] = node.lineno
                elif isinstance(node, ast.ClassDef):
                    for m in node.body:
                        if isinstance(m, ast.FunctionDef | ast.AsyncFunctionDef):
                            fns[(node.name, m.name)] = m.lineno
            files[path] = (MutantLineSpans.load(path), text, fns)
        spans, text, fns = files[path]
        line = None if spans is None else _mutant_line(spans, text, fns, name)
    except Exception:  # the caller falls back to the diff's hunk offset
        line = None
    out[name] = [diff, line]
print(json.dumps(out))
"""


def _function_start(source: str, mutant: str) -> int | None:
    """First line (decorators included) in the original file of the function a mutant changed."""
    tail = mutant.rpartition(".")[2].rsplit("__mutmut_", 1)[0]
    parts = tail.split("ǁ")
    cls, fn = (parts[1], parts[2]) if len(parts) == 3 else (None, tail.removeprefix("x_"))
    tree = ast.parse(source)
    scope: list[ast.stmt] = tree.body
    if cls is not None:
        node = next((n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == cls), None)
        if node is None:
            return None
        scope = node.body
    for n in scope:
        if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef) and n.name == fn:
            return min([n.lineno, *(d.lineno for d in n.decorator_list)])
    return None


def _diff_line(diff: str, start: int | None) -> int | None:
    """The original file's line of a diff's first changed line (the function starts at ``start``)."""
    if start is None:
        return None
    lineno = None
    for line in diff.splitlines():
        m = re.match(r"@@ -(\d+)", line)
        if m:
            lineno = int(m.group(1))
            continue
        if lineno is None or line.startswith(("---", "+++")):
            continue
        if line.startswith(("-", "+")):
            return start + lineno - 1
        lineno += 1
    return None


def run_module(name: str, mod: Module, *, quick: bool, sample: int, seed: int,
               progress: Callable[[str], None], budget_s: float, jobs: int = 2,
               by_line: bool = True) -> ModuleResult:
    """Mutate one module in a scratch copy and run its targeted tests against the mutants."""
    res = ModuleResult()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="daftc-mut-") as tmp:
        work = Path(tmp)
        _copy_tree(work)
        (work / "setup.cfg").write_text(_setup_cfg(mod))
        cpu0 = _children_cpu()
        # 1. write the mutants (no test runs yet), to draw the sample from their names
        gen = _mutmut(work, "generate", "2", timeout=max(budget_s, 600.0))
        cpu_gen = _children_cpu() - cpu0
        names = _meta(work, mod.sources)
        if not names:
            res.error = f"mutmut generated no mutants (exit {gen.returncode}): {gen.stderr[-400:]}"
            return res
        res.generated = len(names)
        chosen = sorted(names)
        if quick and len(chosen) > sample:
            chosen = sorted(random.Random(f"{seed}:{name}").sample(chosen, sample))
        progress(f"{name}: {len(names)} mutants, running {len(chosen)}")
        # 2. one mutmut run for the chosen mutants: the stats run (every targeted test once,
        #    recording which test executes which function), then each mutant against the tests of
        #    its function; the .meta files are polled for progress and the first verdict's time
        first: list[float] = []
        last = [0]

        def poll() -> None:
            done = _meta(work, mod.sources)
            n_done = sum(1 for n in chosen if done.get(n, ("", None))[1] is not None)
            if n_done and not first:
                first.append(time.perf_counter())
            if n_done >= last[0] + max(10, len(chosen) // 10):
                last[0] = n_done
                k = sum(1 for n in chosen if done.get(n, ("", None))[1] in KILLED)
                progress(f"{name}: {n_done}/{len(chosen)} run, {k} killed, {time.perf_counter() - t0:.0f} s")

        left = budget_s - (time.perf_counter() - t0)
        env_extra: dict[str, str] = {}
        if by_line:  # 2a. which test executes which line: each mutant runs only those of its statement
            lines, err = line_coverage(work, mod, timeout=max(left, 600.0))
            if lines is not None:
                env_extra["DAFTC_MUT_LINES"] = str(lines)
            else:
                progress(f"{name}: tests selected by function only ({err})")
            left = budget_s - (time.perf_counter() - t0)
        cpu1 = _children_cpu()
        proc = _mutmut(work, "run", "--max-children", str(jobs), *chosen, timeout=max(left, 120.0), poll=poll,
                       env_extra=env_extra)
        cpu_run = _children_cpu() - cpu1
        cpu_gen += cpu1 - cpu0 - cpu_gen  # + the coverage run
        note = work / "mutants" / "daftc-stats-cpu.json"
        stats_cpu = json.loads(note.read_text())["cpu_s"] if note.exists() else cpu_run
        res.setup_cpu_s = cpu_gen + stats_cpu
        res.mutant_cpu_s = max(cpu_run - stats_cpu, 0.0)
        if note.exists():
            sel = json.loads(note.read_text())
            res.selection = {k: (round(v, 1) if isinstance(v, float) else v) for k, v in sel.items()
                             if k in ("mutants", "function_tests_s", "line_tests_s", "narrowed", "kept",
                                      "no_tests_by_line")}
        done = _meta(work, mod.sources)
        n_done = sum(1 for n in chosen if done[n][1] is not None)
        if proc.returncode == -9:
            res.error = f"time budget spent after {n_done} of {len(chosen)} mutants"
        elif proc.returncode not in (0, 1) and n_done == 0:
            tail = proc.stdout[-400:] + proc.stderr[-400:]
            res.error = f"mutmut run failed (exit {proc.returncode}): {tail}"
        t_end = time.perf_counter()
        # the stats run ends about when the first verdict appears (polled every 5 s)
        res.setup_seconds = (first[0] if first else t_end) - t0
        res.mutant_seconds = t_end - (first[0] if first else t_end)
        done = _meta(work, mod.sources)
        ran = [n for n in chosen if done[n][1] is not None]
        res.mutants = len(ran)
        res.killed = sum(1 for n in ran if done[n][1] in KILLED)
        alive = [n for n in ran if done[n][1] not in KILLED]
        if alive:
            exe = Path(sys.executable)
            proc = subprocess.run([str(exe), "-c", _DIFF_SCRIPT], cwd=work, check=False, capture_output=True,
                                  text=True, input=json.dumps([[n, done[n][0]] for n in alive]), timeout=600)
            diffs = json.loads(proc.stdout) if proc.returncode == 0 and proc.stdout.strip() else {}
            for n in alive:
                src = done[n][0]
                diff, line = diffs.get(n, ["", None])
                if line is None:
                    line = _diff_line(diff, _function_start((ROOT / src).read_text(), n))
                res.survivors.append({"file": src, "line": line, "diff": diff, "mutant": n,
                                      "status": "no tests" if done[n][1] in (5, 33) else "survived"})
    res.seconds = time.perf_counter() - t0
    return res


def _firmware(quick: bool, seed: int, progress: Callable[[str], None],
              jobs: int = 1) -> dict[str, Any] | None:
    """The bench.mutation_firmware module's result, if that driver exists (the C++ logic's mutants)."""
    try:
        fw = importlib.import_module("bench.mutation_firmware")
    except ModuleNotFoundError:
        return None
    try:
        result: dict[str, Any] = fw.run(quick=quick, seed=seed, progress=progress, jobs=jobs)
    except TypeError:  # an older signature: run(quick)
        result = fw.run(quick)
    return result


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help=f"sample mutants per module (default {DEFAULT_SAMPLE})")
    ap.add_argument("--sample", type=int, default=DEFAULT_SAMPLE, help="mutants per module with --quick")
    ap.add_argument("--seed", type=int, default=1, help="the sample's seed")
    ap.add_argument("--modules", default="", help="comma-separated names from the table (default: all)")
    ap.add_argument("--budget-min", type=float, default=0.0,
                    help="minutes for the whole run, shared by the modules (default: 60, 10 with --quick)")
    ap.add_argument("--jobs", type=int, default=2, help="mutmut's workers per module (default 2)")
    ap.add_argument("--no-firmware", action="store_true", help="skip the bench.mutation_firmware module")
    ap.add_argument("--by-function", action="store_true",
                    help="select each mutant's tests by function only (mutmut's own; default: by the"
                         " mutated statement's line coverage too)")
    ap.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    ap.add_argument("--out", type=Path, default=None,
                    help="also write the JSON object here, after each module (a long run's partial result)")
    args = ap.parse_args(argv)
    names = [n for n in args.modules.split(",") if n] or list(MODULES)
    unknown = [n for n in names if n not in MODULES]
    if unknown:
        ap.error(f"unknown module(s) {', '.join(unknown)}; known: {', '.join(MODULES)}")
    if shutil.which("mutmut") is None and not Path(sys.executable).with_name("mutmut").exists():
        ap.error("mutmut is not installed: pip install -e '.[mutation]'")

    def progress(msg: str) -> None:
        print(f"[mutation {time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)

    total_budget = 60.0 * (args.budget_min or (10.0 if args.quick else 60.0))
    if not args.no_firmware:  # the C++ driver runs after the Python modules: keep its share
        total_budget -= FIRMWARE_SHARE * total_budget
    ref_before = reference_workload()
    t_start = time.perf_counter()
    results: dict[str, ModuleResult] = {}
    for i, name in enumerate(names):
        left = total_budget - (time.perf_counter() - t_start)
        share = max(left / (len(names) - i), 30.0)
        progress(f"module {i + 1}/{len(names)}: {name} (budget {share:.0f} s)")
        r = results[name] = run_module(name, MODULES[name], quick=args.quick, sample=args.sample,
                                       seed=args.seed, progress=progress, budget_s=share, jobs=args.jobs,
                                       by_line=not args.by_function)
        progress(f"{name}: {r.killed}/{r.mutants} killed, score {r.score}, {r.seconds:.0f} s"
                 + (f" ({r.error})" if r.error else ""))
        if args.out is not None:
            _write(args.out, _report(args, results, None, ref_before, None, t_start))
    fw = None if args.no_firmware else _firmware(args.quick, args.seed, progress, args.jobs)
    ref_after = reference_workload()
    report = _report(args, results, fw, ref_before, ref_after, t_start)
    if args.out is not None:
        _write(args.out, report)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    _print_table(report)
    return 0


def _write(path: Path, report: dict[str, Any]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(report, indent=2))
    os.replace(tmp, path)


def _report(args: argparse.Namespace, results: dict[str, ModuleResult], fw: dict[str, Any] | None,
            ref_before: dict[str, float], ref_after: dict[str, float] | None, t_start: float
            ) -> dict[str, Any]:
    """The --json object: modules, overall score, survivors (ref_after None: a partial result)."""
    modules: dict[str, dict[str, Any]] = {
        n: {"mutants": r.mutants, "killed": r.killed, "score": r.score, "seconds": round(r.seconds, 1),
            "generated": r.generated, "setup_seconds": round(r.setup_seconds, 1),
            "seconds_per_mutant": None if r.seconds_per_mutant is None else round(r.seconds_per_mutant, 2),
            "projected_full_s": None if r.projected_full_s is None else round(r.projected_full_s),
            "setup_cpu_s": round(r.setup_cpu_s, 1), "mutant_cpu_s": round(r.mutant_cpu_s, 1),
            "cpu_per_mutant": None if r.cpu_per_mutant is None else round(r.cpu_per_mutant, 3),
            "selection": r.selection,
            "projected_full_cpu_s": None if r.projected_full_cpu_s is None else round(r.projected_full_cpu_s),
            **({"error": r.error} if r.error else {})} for n, r in results.items()}
    survivors = [s for r in results.values() for s in r.survivors]
    if fw is not None:
        for n, m in fw.get("modules", {}).items():
            modules[n] = m
        survivors += fw.get("survivors", [])
    total = sum(m["mutants"] for m in modules.values())
    killed = sum(m["killed"] for m in modules.values())
    report = {"tool": f"{TOOL} {TOOL_VERSION}", "quick": args.quick, "seed": args.seed,
              "sample": args.sample if args.quick else None, "modules": modules,
              "overall_score": killed / total if total else None, "mutants": total, "killed": killed,
              "survivors": survivors, "seconds": round(time.perf_counter() - t_start, 1),
              # the full run's projection on an otherwise idle 2-core machine: measured CPU per
              # mutant x mutants (+ the setups' CPU), over the Python modules measured, / 2 cores
              "projected_full_cpu_s": round(proj) if (proj := sum(
                  r.projected_full_cpu_s or 0.0 for r in results.values())) else None,
              "projected_full_wall_2_cores_s": round(proj / 2.0) if proj else None,
              "reference": {"before": ref_before, "after": ref_after}}
    return report


def _print_table(report: dict[str, Any]) -> None:
    modules, survivors = report["modules"], report["survivors"]
    total, killed = report["mutants"], report["killed"]
    ref_before, ref_after = report["reference"]["before"], report["reference"]["after"]
    print(f"{'module':28s} {'mutants':>8s} {'killed':>7s} {'score':>6s} {'s':>7s} {'of':>6s} {'setup s':>8s}"
          f" {'CPU s/mut':>9s} {'full CPU s':>10s}")
    for n, m in modules.items():
        score = "-" if m["score"] is None else f"{m['score']:.2f}"
        spm, full = m.get("cpu_per_mutant"), m.get("projected_full_cpu_s")
        print(f"{n:28s} {m['mutants']:8d} {m['killed']:7d} {score:>6s} {m.get('seconds', 0):7.0f}"
              f" {m.get('generated', m['mutants']):6d} {m.get('setup_seconds', 0):8.0f}"
              f" {'-' if spm is None else f'{spm:.2f}':>9s} {'-' if full is None else str(full):>10s}"
              + (f"  ({m['error']})" if m.get("error") else ""))
    overall = "-" if report["overall_score"] is None else f"{report['overall_score']:.3f}"
    print(f"{'overall':28s} {total:8d} {killed:7d} {overall:>6s} {report['seconds']:7.0f}")
    if report.get("projected_full_wall_2_cores_s"):
        print(f"projected full run of these Python modules: {report['projected_full_cpu_s']} CPU-s,"
              f" {report['projected_full_wall_2_cores_s'] / 60:.0f} min on 2 idle cores")
    if survivors:
        print(f"\nsurvivors ({len(survivors)}):")
        for s in survivors:
            print(f"\n{s['file']}:{s['line']}  {s.get('status', '')}")
            lines = s["diff"].splitlines()
            for ln in (x for x in lines if x[:1] in "+-" and not x.startswith(("---", "+++"))):
                print(f"    {ln}")
    print(f"\nreference workload (bench/reference.py): {ref_before['reference_ms']:.1f} ms before, "
          f"{ref_after['reference_ms']:.1f} ms after (median of {ref_before['repeats']})")


if __name__ == "__main__":
    with contextlib.suppress(KeyboardInterrupt):
        sys.exit(main())
