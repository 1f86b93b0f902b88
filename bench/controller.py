"""Benchmark the team controller's compute per tick (FDI + SMC), batched bank vs filterpy objects.

    python bench/controller.py [--ticks N] [--warmup W] [--sizes 4,16,64] [--numpy-bank]
                               [--config FILE|defaults] [--compare-agents] [--compare-plain] [--safety]
                               [--json]

For each team size it runs the controller section of the shipped demo configuration (host/demo.yaml:
the all-sensor bank; --config another lab file, or "defaults") in closed loop with sim_robot.physics
(physics, noise and bookkeeping are outside the timed region), fed what host.runtime.odometry hands
the controller (TELEMETRY sampled one tick earlier with wheels, gyro, battery and the applied duty,
and a pose of then), in the same process: with the batched EKF bank (the default; compiled,
host/estimation/bank_kernel.py, when the host has a C compiler), with --numpy-bank also the numpy
BatchedBank interleaved tick by tick with it (the same load on both: the fair A/B on a shared
machine; the ratios are reported), and once with the naive bank of one filterpy
``ExtendedKalmanFilter`` object per filter (3 per robot).  It times every ``TeamController.tick``
call (the whole per-tick work:
healthy-motor twin, link check, EKF banks, hypothesis tests, references, trackers, SMCs, messages)
and, inside it, the estimator step alone and the safety filter alone (docs/safety.md; the team on
a polygon with neighbours 0.42 m apart, so the filter checks every pair but rarely needs a QP).
Figures are medians and 99th percentiles in ms over N
timed ticks after W warm-up ticks.  The controller is single-threaded (BLAS threads forced to 1), so
it uses one core; --cpu N pins it to core N as well.  The garbage collector stays on; the objects
built during setup are frozen (gc.freeze) first, as the real-time loop should do.  On a shared
machine the wall-clock p99 mostly measures preemption by other processes, so the thread's CPU time
per tick (time.thread_time) is reported beside it.  The fixed reference workload
(bench/reference.py) is timed before and after the cases in the same run, so figures from a loaded
or different machine can be read against its speed at the time.
``--agents batched|per-agent`` forces the agents' implementation (host.team.batch, or one RobotAgent
each: the reference) instead of the controller's default ``auto`` (batched, with the compiled control
law host.team.batch_kernel when it loads; ``DAFTC_AGENTS=numpy`` in the environment: the numpy law,
batched from 8 robots).  ``--compare-plain`` also runs the plain references interleaved (the tick's
per-robot glue, ``TeamController(glue="plain")``, and with ``--safety`` the safety filter's numpy
screening) and reports the ratios.  ``--compare-agents`` also runs the per-agent reference interleaved tick by
tick with the default, and the batch with its numpy law, and reports the ratios (the same-run
A/B).  Every run also times a fixed jitter probe (a workload that allocates nothing) between the
ticks: its CPU p99 / median is the machine's spread, to read the tick's p99 / median against.
Targets (batched, wall-clock p99 per tick): the standing budget 64 robots ≤ 5 ms; issue 16's
64 robots ≤ 2.5 ms and 4 robots ≤ 0.5 ms.  ``--skip-filterpy`` leaves out the (slow) filterpy runs.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import gc  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

TARGETS = (  # (robots, wall-clock p99 limit in ms, where the target comes from)
    (64, 5.0, "standing budget"),
    (64, 2.5, "issue 16"),
    (4, 0.5, "issue 16"),
)

import numpy as np  # noqa: E402

from bench.reference import reference_workload  # noqa: E402
from host.config import load_lab_config  # noqa: E402
from host.control.formation import robot_reference  # noqa: E402
from host.estimation.bank import BatchedBank  # noqa: E402
from host.team import batch_kernel  # noqa: E402
from host.team.config import TeamControllerConfig  # noqa: E402
from host.team.controller import GLUE_ENV, Measurement, TeamController  # noqa: E402
from sim_robot.physics import RobotParams, RobotState, step_robot  # noqa: E402

DEMO_CONFIG = Path(__file__).resolve().parent.parent / "host" / "demo.yaml"


def controller_config(path: str | None) -> TeamControllerConfig:
    """The controller section of the lab configuration at path (the shipped demo's, host/demo.yaml,
    by default: the all-sensor bank with adaptive noise and the 2-tick fusion horizon); "defaults":
    TeamControllerConfig() as built in."""
    if path == "defaults":
        return TeamControllerConfig()
    return load_lab_config(path or DEMO_CONFIG).controller


class Case:
    """One team size and bank in closed loop with sim_robot.physics; :meth:`tick` runs (and times) one
    controller tick, so several cases can be interleaved tick by tick in one run (the same load on
    each: the only fair A/B on a shared machine).  bank "numpy" replaces the compiled bank by the
    numpy BatchedBank (host.estimation.bank_kernel's reference)."""

    def __init__(self, n_robots: int, backend: str, seed: int = 0, agents: str = "auto",
                 base: TeamControllerConfig | None = None, bank: str = "default") -> None:
        base = base if base is not None else controller_config(None)
        # a polygon whose neighbours are at least 0.42 m apart: closer than the safety filter's d_min
        # plus margins (docs/safety.md) the filter would be pushing the whole team apart on every tick
        radius = max(0.3 * max(1.0, math.sqrt(n_robots / 4)), 0.21 / math.sin(math.pi / n_robots))
        cfg = replace(base, estimator=replace(base.estimator, backend=backend),  # a polygon: the
                      formation=replace(base.formation, radius=radius, plans=()))  # demo's plans stop at 4
        self.n = n_robots
        self.ids = ids = list(range(1, n_robots + 1))
        self.ctl = ctl = TeamController(ids, cfg, agents=agents)
        if bank == "numpy":
            ctl.estimator.bank = BatchedBank(n_robots, cfg.estimator.ekf, cfg.robot.r, cfg.robot.L)
        self.bank = type(ctl.estimator.bank).__name__
        # which agents ran: one RobotAgent each, or the batch with its compiled or numpy law
        self.agents = "per-agent" if ctl.batch is None else f"batched-{ctl.batch.law}"
        self.params = params = RobotParams()
        self.rho = params.r / (2.0 * params.L)
        self.volts = cfg.robot.motor.v_supply
        # the duties sent one and two ticks ago: a sample taken one tick ago reports the older one (it
        # was applied over the interval that ends at the sample; host.estimation.latency)
        self.sent: dict[int, list[tuple[float, float]]] = {r: [(0.0, 0.0), (0.0, 0.0)] for r in ids}
        self.rng = np.random.default_rng(seed)
        self.sd = np.sqrt([cfg.estimator.ekf.r_xy, cfg.estimator.ekf.r_xy, cfg.estimator.ekf.r_phi])
        self.states = {}
        for r in ids:
            ref = robot_reference(ctl.path, 0.0, 1.0, ctl.agents[r].offset())
            self.states[r] = RobotState(ref.x, ref.y, ref.phi, 0.0, 0.0)
        self.est_time: list[float] = []
        inner = ctl.estimator.step
        est_time = self.est_time

        def timed_step(*args, **kwargs):  # the estimator step alone, inside the tick (wall clock: a CPU
            # clock read inside the tick is a system call on this VM, which perturbs the tick it times)
            t0 = time.perf_counter()
            inner(*args, **kwargs)
            est_time.append(time.perf_counter() - t0)

        ctl.estimator.step = timed_step  # type: ignore[method-assign]
        self.safety_time: list[float] = []
        self.safety_cpu: list[float] = []
        if ctl.safety is not None:  # the safety filter alone, inside the tick (docs/safety.md §5)
            inner_safety = ctl.safety.step
            safety_time, safety_cpu = self.safety_time, self.safety_cpu

            def timed_safety(*args, **kwargs):
                c0, t0 = time.thread_time(), time.perf_counter()
                out = inner_safety(*args, **kwargs)
                safety_time.append(time.perf_counter() - t0)
                safety_cpu.append(time.thread_time() - c0)
                return out

            ctl.safety.step = timed_safety  # type: ignore[method-assign]
        self.tick_time: list[float] = []
        self.tick_cpu: list[float] = []
        self.k = 0

    def tick(self, dt: float = 0.01) -> None:
        self.k += 1
        t = self.k * dt
        noise = self.rng.standard_normal((self.n, 6))
        sd, sent, states, rho = self.sd, self.sent, self.states, self.rho
        meas = {}
        for i, r in enumerate(self.ids):  # what host.runtime.odometry hands the controller: TELEMETRY
            # (wheels, gyro, battery, the duty applied) sampled one tick ago, and a pose of then
            st = states[r]
            nz = noise[i]
            meas[r] = Measurement(st.x + sd[0] * nz[0], st.y + sd[1] * nz[1], st.phi + sd[2] * nz[2],
                                  st.omega_r + 0.05 * nz[3], st.omega_l + 0.05 * nz[4], t - dt,
                                  battery_voltage=self.volts, applied_duty=sent[r][0],
                                  gyro_z=rho * (st.omega_r - st.omega_l) + 0.003 * nz[5],
                                  pose_stamp=t - dt)
        c0 = time.thread_time()
        t0 = time.perf_counter()
        cmds = self.ctl.tick(meas, dt)
        self.tick_time.append(time.perf_counter() - t0)
        self.tick_cpu.append(time.thread_time() - c0)
        for r in self.ids:
            c = cmds[r]
            sent[r] = [sent[r][1], (c.duty_right / 255, c.duty_left / 255) if c.enable else (0.0, 0.0)]
            states[r] = step_robot(states[r], c.duty_right / 255, c.duty_left / 255, self.params, dt)

    def summary(self, warmup: int) -> dict[str, float | str]:
        tt = np.array(self.tick_time[warmup:]) * 1e3
        et = np.array(self.est_time[warmup:]) * 1e3
        ct = np.array(self.tick_cpu[warmup:]) * 1e3
        st = np.array(self.safety_time[warmup:] or [0.0]) * 1e3
        sc = np.array(self.safety_cpu[warmup:] or [0.0]) * 1e3
        return {"bank": self.bank, "agents": self.agents,
                "safety_median_ms": float(np.median(st)), "safety_p99_ms": float(np.percentile(st, 99)),
                "safety_cpu_median_ms": float(np.median(sc)),
                "safety_cpu_p99_ms": float(np.percentile(sc, 99)),
                "tick_median_ms": float(np.median(tt)), "tick_p99_ms": float(np.percentile(tt, 99)),
                "tick_cpu_median_ms": float(np.median(ct)), "tick_cpu_p99_ms": float(np.percentile(ct, 99)),
                "estimator_median_ms": float(np.median(et)), "estimator_p99_ms": float(np.percentile(et, 99))}


_PROBE = np.ones((4, 3, 5, 5))


def _probe_work() -> float:
    """A fixed ~0.3 ms of pure Python and small numpy calls that allocates nothing that lives: its
    spread (p99 / median) is the machine's (preemption, caches, steal), not any code's."""
    acc = 0.0
    for i in range(2500):
        acc += i * 0.5
    for _ in range(60):
        acc += float(_PROBE.sum())
    return acc


class Probe:
    """The jitter probe, timed like a tick (thread CPU time and wall) between the cases' ticks."""

    def __init__(self) -> None:
        self.cpu: list[float] = []
        self.wall: list[float] = []

    def tick(self) -> None:
        c0 = time.thread_time()
        t0 = time.perf_counter()
        _probe_work()
        self.wall.append(time.perf_counter() - t0)
        self.cpu.append(time.thread_time() - c0)

    def summary(self, warmup: int) -> dict[str, float]:
        ct, wt = np.array(self.cpu[warmup:]) * 1e3, np.array(self.wall[warmup:]) * 1e3
        return {"cpu_median_ms": float(np.median(ct)), "cpu_p99_ms": float(np.percentile(ct, 99)),
                "cpu_p99_over_median": float(np.percentile(ct, 99) / np.median(ct)),
                "wall_median_ms": float(np.median(wt)), "wall_p99_ms": float(np.percentile(wt, 99))}


def run_cases(cases: list[Case], ticks: int, warmup: int, probe: Probe | None = None
              ) -> list[dict[str, float | str]]:
    """Run the cases interleaved, one tick of each in turn (and the probe after each round), and
    summarise each."""
    gc.collect()
    gc.freeze()  # what a real-time loop does after setup: long-lived objects leave the GC's scans
    for _ in range(warmup + ticks):
        for case in cases:
            case.tick()
        if probe is not None:
            probe.tick()
    return [case.summary(warmup) for case in cases]


def run_case(n_robots: int, backend: str, ticks: int, warmup: int, seed: int = 0,
             agents: str = "auto", base: TeamControllerConfig | None = None,
             bank: str = "default") -> dict[str, float | str]:
    """One case alone (see :class:`Case`)."""
    return run_cases([Case(n_robots, backend, seed, agents, base, bank)], ticks, warmup)[0]


def check_targets(results: dict[str, dict]) -> list[dict]:
    """Each target of TARGETS whose team size was run: its figure, limit and whether it is met."""
    out = []
    for n, limit, source in TARGETS:
        r = results.get(str(n))
        if r is None:
            continue
        v = r["batched"]["tick_p99_ms"]
        out.append({"robots": n, "figure": "tick_p99_ms", "value": v, "limit_ms": limit, "source": source,
                    "met": v <= limit, "cpu_p99_ms": r["batched"]["tick_cpu_p99_ms"]})
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=500)
    ap.add_argument("--warmup", type=int, default=100)
    ap.add_argument("--sizes", default="4,16,64")
    ap.add_argument("--cpu", type=int, default=None, help="pin the process to this core")
    ap.add_argument("--skip-filterpy", action="store_true", help="leave out the filterpy comparison")
    ap.add_argument("--agents", choices=("auto", "batched", "per-agent"), default="auto",
                    help="auto (the controller's default), host.team.batch, one RobotAgent each")
    ap.add_argument("--config", default=None, help="lab configuration whose controller section is timed "
                    "(default: the shipped demo's, host/demo.yaml; 'defaults': the built-in defaults)")
    ap.add_argument("--numpy-bank", action="store_true",
                    help="also run the numpy BatchedBank (the compiled bank's reference), interleaved "
                    "tick by tick with the default so both see the same load; reports the ratios")
    ap.add_argument("--compare-agents", action="store_true",
                    help="also run one RobotAgent per robot (the plain reference of the batched agents), "
                    "interleaved tick by tick with the default; reports the ratios")
    ap.add_argument("--compare-plain", action="store_true",
                    help="also run the plain references interleaved: the tick's per-robot glue "
                         "(glue='plain') and, with --safety, the numpy safety screening")
    ap.add_argument("--safety", action="store_true",
                    help="switch the safety filter on (controller.safety.enabled; the demo ships it off)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    base = controller_config(args.config)
    if args.safety:  # issue 17: the budget with the safety filter on (docs/safety.md)
        base = replace(base, safety=replace(base.safety, enabled=True))
    if args.cpu is not None:
        os.sched_setaffinity(0, {args.cpu})
    sizes = [int(s) for s in args.sizes.split(",")]
    ref_before = reference_workload(repeats=3)
    results: dict[str, dict] = {}
    for n in sizes:
        cases = [Case(n, "batched", agents=args.agents, base=base)]
        if args.numpy_bank:
            cases.append(Case(n, "batched", agents=args.agents, base=base, bank="numpy"))
        if args.compare_agents:
            cases.append(Case(n, "batched", agents="per-agent", base=base))
            os.environ[batch_kernel.ENV] = "numpy"  # the batch with its numpy law (read at construction)
            try:
                cases.append(Case(n, "batched", agents="batched", base=base))
            finally:
                del os.environ[batch_kernel.ENV]
        if args.compare_plain:  # the plain references (one call per robot; numpy safety screening)
            os.environ[GLUE_ENV] = "plain"
            try:
                plain = Case(n, "batched", agents=args.agents, base=base)
            finally:
                del os.environ[GLUE_ENV]
            if plain.ctl.safety is not None:
                plain.ctl.safety.screen = None
            cases.append(plain)
        probe = Probe()
        summaries = run_cases(cases, args.ticks, args.warmup, probe)
        if args.compare_plain:
            pl = summaries.pop()
        batched = summaries[0]
        entry: dict = {"batched": batched, "tick_p99_ms": batched["tick_p99_ms"],
                       "tick_median_ms": batched["tick_median_ms"],
                       "estimator_share": batched["estimator_median_ms"] / batched["tick_median_ms"],
                       "controller_median_ms": batched["tick_median_ms"] - batched["estimator_median_ms"]}
        if args.numpy_bank:
            nb = summaries[1]
            entry.update(numpy_bank=nb, ratio_numpy_bank={
                key: nb[key] / batched[key] for key in ("tick_median_ms", "tick_p99_ms", "tick_cpu_median_ms",
                                                        "estimator_median_ms")})
        if args.compare_plain:
            keys = ("tick_median_ms", "tick_p99_ms", "tick_cpu_median_ms", "tick_cpu_p99_ms",
                    "safety_cpu_median_ms", "safety_cpu_p99_ms")
            entry.update(plain=pl, ratio_plain={key: pl[key] / batched[key] if batched[key] else math.nan
                                                for key in keys})
        entry["probe"] = probe.summary(args.warmup)
        entry["tick_cpu_p99_over_median"] = batched["tick_cpu_p99_ms"] / batched["tick_cpu_median_ms"]
        if args.compare_agents:
            keys = ("tick_median_ms", "tick_p99_ms", "tick_cpu_median_ms", "tick_cpu_p99_ms")
            pa, nl = summaries[-2], summaries[-1]
            entry.update(per_agent=pa, ratio_per_agent={key: pa[key] / batched[key] for key in keys},
                         numpy_law=nl, ratio_numpy_law={key: nl[key] / batched[key] for key in keys})
        if not args.skip_filterpy:
            naive = run_case(n, "filterpy", args.ticks, args.warmup, agents=args.agents, base=base)
            entry.update(filterpy=naive,
                         ratio_tick_median=naive["tick_median_ms"] / batched["tick_median_ms"],
                         ratio_estimator_median=naive["estimator_median_ms"] / batched["estimator_median_ms"])
        entry["target_met"] = n != 64 or batched["tick_p99_ms"] <= 5.0
        results[str(n)] = entry
    ref_after = reference_workload(repeats=3)
    out = {"benchmark": "controller", "ticks": args.ticks, "warmup": args.warmup, "agents": args.agents,
           "safety": base.safety.enabled,
           "bank": results[str(sizes[0])]["batched"]["bank"] if sizes else None,
           "config": str(args.config or DEMO_CONFIG.relative_to(DEMO_CONFIG.parent.parent)),
           "python": platform.python_version(), "numpy": np.__version__, "machine": platform.machine(),
           "results": results, "targets": check_targets(results),
           "reference": {"before": ref_before, "after": ref_after}}
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"controller tick (FDI + SMC), agents {args.agents}, {args.ticks} timed ticks after {args.warmup} "
          "warm-up, one core, ms")
    print("(cpu: the thread's CPU time; est.: the estimator step alone; rest: the tick's median minus it)")
    print(f"{'robots':>6} | {'batched tick med':>16} {'p99':>7} {'cpu med':>7} {'cpu p99':>7} "
          f"{'est. med':>8} {'rest med':>8} | {'filterpy tick med':>17} {'p99':>7} | "
          f"{'ratio':>6} | {'est. filterpy':>13} {'ratio':>6} | {'safety med':>10} {'p99':>7}")
    for n, r in results.items():
        b = r["batched"]
        line = (f"{n:>6} | {b['tick_median_ms']:>16.3f} {b['tick_p99_ms']:>7.3f} "
                f"{b['tick_cpu_median_ms']:>7.3f} {b['tick_cpu_p99_ms']:>7.3f} "
                f"{b['estimator_median_ms']:>8.3f} {r['controller_median_ms']:>8.3f} | ")
        if "filterpy" in r:
            f = r["filterpy"]
            line += (f"{f['tick_median_ms']:>17.3f} {f['tick_p99_ms']:>7.3f} | "
                     f"{r['ratio_tick_median']:>5.1f}x | "
                     f"{f['estimator_median_ms']:>13.3f} {r['ratio_estimator_median']:>5.1f}x")
        else:
            line += f"{'skipped':>17} {'':>7} | {'':>6} | {'':>13} {'':>6}"
        line += f" | {b['safety_median_ms']:>10.3f} {b['safety_p99_ms']:>7.3f}"
        print(line)
        print(f"{'':>6} | agents {b['agents']}; cpu p99 / median {r['tick_cpu_p99_over_median']:.2f}; jitter "
              f"probe (a fixed workload between the ticks): cpu med {r['probe']['cpu_median_ms']:.3f} p99 "
              f"{r['probe']['cpu_p99_ms']:.3f} (p99 / median {r['probe']['cpu_p99_over_median']:.2f})")
        if "per_agent" in r:
            pa, ratio = r["per_agent"], r["ratio_per_agent"]
            print(f"{'':>6} | per-agent reference (interleaved): tick cpu med {pa['tick_cpu_median_ms']:.3f} "
                  f"p99 {pa['tick_cpu_p99_ms']:.3f}, wall med {pa['tick_median_ms']:.3f}; per-agent / "
                  f"{b['agents']}: cpu med {ratio['tick_cpu_median_ms']:.2f}x, cpu p99 "
                  f"{ratio['tick_cpu_p99_ms']:.2f}x")
            nl, ratio = r["numpy_law"], r["ratio_numpy_law"]
            print(f"{'':>6} | batched, numpy law (interleaved): tick cpu med {nl['tick_cpu_median_ms']:.3f} "
                  f"p99 {nl['tick_cpu_p99_ms']:.3f}; numpy law / {b['agents']}: cpu med "
                  f"{ratio['tick_cpu_median_ms']:.2f}x, cpu p99 {ratio['tick_cpu_p99_ms']:.2f}x")
        if "plain" in r:
            pl, ratio = r["plain"], r["ratio_plain"]
            what = "plain glue + numpy safety screening" if out["safety"] else "plain glue"
            print(f"{'':>6} | {what} (interleaved): "
                  f"tick cpu med {pl['tick_cpu_median_ms']:.3f} p99 {pl['tick_cpu_p99_ms']:.3f}; plain / "
                  f"default: cpu med {ratio['tick_cpu_median_ms']:.2f}x, "
                  f"cpu p99 {ratio['tick_cpu_p99_ms']:.2f}x"
                  + (f"; safety filter cpu med {b['safety_cpu_median_ms']:.3f} vs plain "
                     f"{pl['safety_cpu_median_ms']:.3f} ({ratio['safety_cpu_median_ms']:.2f}x)"
                     if out["safety"] else ""))
        if "numpy_bank" in r:
            nb, ratio = r["numpy_bank"], r["ratio_numpy_bank"]
            print(f"{'':>6} | numpy bank (interleaved): tick med {nb['tick_median_ms']:.3f} p99 "
                  f"{nb['tick_p99_ms']:.3f} cpu med {nb['tick_cpu_median_ms']:.3f} est. med "
                  f"{nb['estimator_median_ms']:.3f}; numpy / {b['bank']}: tick med "
                  f"{ratio['tick_median_ms']:.2f}x, cpu med {ratio['tick_cpu_median_ms']:.2f}x, est. med "
                  f"{ratio['estimator_median_ms']:.2f}x")
    for t in out["targets"]:
        print(f"target {t['robots']} robots p99 <= {t['limit_ms']:g} ms ({t['source']}, batched, "
              f"wall clock): {t['value']:.3f} ms, {'met' if t['met'] else 'NOT met'}; "
              f"p99 of the thread's CPU time (immune to preemption by other processes): "
              f"{t['cpu_p99_ms']:.3f} ms")
    print(f"reference workload: {ref_before['reference_ms']:.0f} ms before, "
          f"{ref_after['reference_ms']:.0f} ms after the cases "
          f"(median of {ref_before['repeats']}; bench/reference.py)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
