"""Benchmark a large team split across processes: 64 robots, 4 gateways, 1 process vs 4 over Zenoh.

    python bench/scale.py [--robots 64] [--gateways 4] [--processes 1,4] [--clocks lockstep,wall]
                          [--duration 2.0] [--json]

Each gateway's robots (robot ids 16g+1..16g+16 for gateway g with 64 robots on 4) are one group of
agents (host.agent.group.run_group: the controller of the demo configuration, host/demo.yaml, for
the group's robots in the whole team's graph, ring; formation a polygon; the robots simulated on
their own, host.agent.world).  ``processes`` 1: every group in this process on the in-process bus;
4: one worker process per gateway (``python bench/scale.py --worker``), over the Zenoh team bus on
localhost (worker 0 listens, the others connect to it).  ``clocks``: lockstep (the processes tick
together in simulated time: the bus's clock marks) and wall (each process ticks every 10 ms of wall
time from one shared start; the messages of the other processes are applied when they have
arrived).  Per case: ``tick_compute_p99_ms`` per process (each TeamController.tick, wall clock,
without its bus deliver, which in lockstep waits for the peers: ``deliver_p99_ms``),
``neighbour_age_ms`` {p50, p99} (the age of every neighbour error an agent read: simulated in
lockstep, the shared wall clock in wall), ``formation_error_rms_m`` (RMS over ticks after 0.5 s of
the team's largest pairwise formation error), ``overruns`` (ticks that started more than a period
late or computed for longer than a period; wall only) and, in lockstep, ``same_as_one_process``
(every robot's COMMAND digest equals the 1-process lockstep run's).  Targets (wall clock,
localhost): neighbour age p99 ≤ 15 ms, 0 overruns.  The fixed reference workload (bench/reference.py)
is timed before and after the cases in the same run.

Also per case: ``cpu_ms_per_tick`` per process ({process, main_thread}: CPU time per tick, the
whole process with Zenoh's threads and the agents' thread alone; comparable under load, unlike
the wall-clock figures) and, in wall clock, ``stages_ms`` (p50/p99/n, ms after a message's tick was
due on the shared wall clock): ``tick_late`` (how late the ticks woke), ``publish`` (when a process
put its messages), ``receive`` (when another process's messages reached a reader's Zenoh callback);
the read is ``neighbour_age_ms`` (docs/architecture.md, "Wall clock: where a neighbour's age comes
from").  A/B switches for the design's choices: ``--deliver-at-end`` (the bus delivers at the end
of each tick, the design before, instead of at the start of the next), ``--no-express`` (batched
Zenoh publishers); ``ZENOH_RUNTIME`` in the environment overrides the bus's thread setting.

``--emulated`` adds one case through the emulator's gateways (``radio: emulated``): a whole
``Mission`` (host/runtime/mission.py) on ``sim://four_gateways?gateway=0..3`` (64 robots, 4 x 16;
``sim://two_gateways`` for ``--robots 4 --gateways 2``), one GatewayLink per gateway, lockstep, in
this process; its ``tick_compute_p99_ms`` is the mission's whole tick (4 collects, the controller,
4 writes, the log-less record), ``neighbour_age_ms`` is not measured there (null),
``formation_error_rms_m`` the same RMS over the mission's per-tick formation error.  And one case
of the same mission split over one ``daftc agent --gateway K`` process per gateway (lockstep over
Zenoh on localhost; host/agent/gateway_group.py): ``outcome`` (each process's), per-process
``tick_compute_p99_ms`` (each mission's whole tick, its peers' waits excluded), and
``same_as_one_process`` (every robot's COMMAND payloads, sha256 over the run, equal to the
1-process emulated mission's); its formation error is not gathered (null).  Without it the
gateways' radio is not modelled (the robots are simulated directly).  The safety filter is off in
every case (in the split cases it would see only its own process's robots).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import socket  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench.reference import reference_workload  # noqa: E402
from host.agent.group import GroupRun, formation_error_rms, percentiles, run_group  # noqa: E402
from host.cli_mission import DEMO_CONFIG  # noqa: E402
from host.config import load_lab_config  # noqa: E402
from host.team.bus import InProcessBus  # noqa: E402
from host.team.config import TeamControllerConfig  # noqa: E402

DT = 0.01
EXPRESS = [True]  # the workers' Zenoh publishers express (--no-express: batched)
AT_END = [False]  # the workers deliver at the end of each tick (--deliver-at-end)
SETTLE_S = 0.5


def team_config(n: int) -> TeamControllerConfig:
    """The demo's controller for n robots: formation a polygon (the demo's plans stop at 4), neighbours
    at least 0.42 m apart (as bench/controller.py), the safety filter off (module docstring)."""
    base = load_lab_config(DEMO_CONFIG).controller
    radius = max(0.3 * max(1.0, math.sqrt(n / 4)), 0.21 / math.sin(math.pi / n))
    return replace(base, formation=replace(base.formation, radius=radius, plans=()),
                   safety=replace(base.safety, enabled=False))


def groups(n: int, gateways: int) -> list[list[int]]:
    """Robot ids 1..n split over the gateways in order, as evenly as they go."""
    ids = list(range(1, n + 1))
    size = math.ceil(n / gateways)
    return [ids[g * size:(g + 1) * size] for g in range(gateways) if ids[g * size:(g + 1) * size]]


def _summary(results: list[dict], n: int, gateways: int, processes: int, clock: str) -> dict:
    ages = np.concatenate([np.asarray(r["neighbour_age_ms"], dtype=float) for r in results])
    deviation = {int(k): np.asarray(v, dtype=float) for r in results for k, v in r["deviation"].items()}
    return {"robots": n, "gateways": gateways, "processes": processes, "clock": clock,
            "tick_compute_p99_ms": [round(float(np.percentile(r["tick_compute_ms"], 99)), 3)
                                    for r in results],
            "tick_compute_p50_ms": [round(float(np.percentile(r["tick_compute_ms"], 50)), 3)
                                    for r in results],
            "deliver_p99_ms": [round(float(np.percentile(r["deliver_ms"], 99)), 3) for r in results],
            "neighbour_age_ms": {"p50": round(float(np.percentile(ages, 50)), 3),
                                 "p99": round(float(np.percentile(ages, 99)), 3)},
            "formation_error_rms_m": round(formation_error_rms(deviation, round(SETTLE_S / DT)), 6),
            "overruns": int(sum(r["overruns"] for r in results)),
            "deliver_timeouts": int(sum(r["bus"].get("deliver_timeouts", 0) for r in results)),
            "digest": {k: v for r in results for k, v in r["digest"].items()},
            "stages_ms": _stage_summary(results),
            "cpu_ms_per_tick": [r.get("cpu_ms_per_tick", {}) for r in results]}


def _stage_summary(results: list[dict]) -> dict:
    """Wall clock: the neighbour age per stage (host.agent.group._stages), over every process, in ms
    after the message's tick was due: tick_late (a tick's wake-up), publish (the put), receive (its
    arrival in another process), read (the age when an agent read it: neighbour_age_ms)."""
    out = {}
    for key in ("tick_late_ms", "publish_ms", "receive_ms"):
        values = [v for r in results for v in r.get("stages", {}).get(key, [])]
        if values:
            out[key.removesuffix("_ms")] = percentiles(values)
    return out


def one_process(n: int, gateways: int, clock: str, duration: float) -> dict:
    team = list(range(1, n + 1))
    bus = InProcessBus(team)
    res = run_group(team_config(n), team, team, bus, duration=duration, dt=DT, clock=clock)
    return _summary([res.to_json()], n, gateways, 1, clock)


EMULATED = {(64, 4): "four_gateways", (4, 2): "two_gateways"}  # sim_robot/scenarios/multi/


def _emulated_lab(n: int, gateways: int, bus: str = "") -> tuple[str, str]:
    """(scenario name, lab file text) of the ``--emulated`` cases: the shipped multi-gateway scenario's
    gateways, the demo configuration, a polygon formation of team_config(n)'s radius for n > 4
    (the demo's plans stop at 4), and ``bus`` (a team_bus: section) in front."""
    from sim_robot.multi import load_multi

    name = EMULATED.get((n, gateways))
    if name is None:
        raise SystemExit(f"--emulated: no shipped multi-gateway scenario for {n} robots on {gateways} "
                         f"gateways (have: {sorted(EMULATED)})")
    scenario = load_multi(name)
    lines = [f"  - {{port: \"sim://{name}?gateway={g}\", channel: {p.channel}, robots: {list(p.team_ids)}, "
             f"radio_ids: {list(p.radio_ids)}}}" for g, p in enumerate(scenario.parts)]
    base = DEMO_CONFIG.read_text()
    if n > 4:
        start = base.index("  formation:\n")
        end = base.index("\n", base.index("[[0.0, 0.75]", start)) + 1
        radius = team_config(n).formation.radius
        base = base[:start] + f"  formation:\n    radius: {radius!r}\n" + base[end:]
    text = "gateways:\n" + "\n".join(lines) + "\n" + bus + base
    return name, text.replace("robots: [1, 2, 3, 4]", f"robots: {scenario.team}", 1)


def through_gateways(n: int, gateways: int, duration: float) -> tuple[dict, dict[str, str]]:
    """The ``--emulated`` 1-process case (module docstring) and every robot's COMMAND digest."""
    from host.agent.gateway_group import GroupMission
    from host.config import parse_lab_config
    from host.runtime.mission import MissionOptions

    _, text = _emulated_lab(n, gateways)
    cfg = parse_lab_config(text, "bench")
    m = GroupMission(MissionOptions(cfg, "", config_text=text, duration_s=duration))
    summary = m.run().summary
    errors = np.asarray(m.formation_errors[round(SETTLE_S / DT):])
    return ({"robots": n, "gateways": gateways, "processes": 1, "clock": "lockstep", "radio": "emulated",
             "outcome": summary["outcome"],
             "tick_compute_p99_ms": [m.stats_for_bench.percentiles_ms(m.stats_for_bench.compute, (99,))[0]],
             "neighbour_age_ms": {"p50": None, "p99": None},
             "formation_error_rms_m": float(np.sqrt(np.mean(errors ** 2))) if errors.size else float("nan"),
             "overruns": m.stats_for_bench.overruns, "deliver_timeouts": 0, "digest": ""},
            {str(r): d for r, d in m.digests().items()})


def agents_through_gateways(n: int, gateways: int, duration: float, reference: dict[str, str]) -> dict:
    """The ``--emulated`` split case: one ``daftc agent --gateway K`` process per gateway, lockstep
    over Zenoh on localhost; ``same_as_one_process``: every robot's COMMAND digest equals the
    1-process emulated mission's (``reference``)."""
    port = _port()
    bus = (f"team_bus:\n  backend: zenoh\n  key_prefix: daftc_bench/{os.getpid()}/agents\n"
           "  deliver_timeout_s: 60.0\n")
    _, text = _emulated_lab(n, gateways, bus)
    with tempfile.TemporaryDirectory() as tmp:
        lab = Path(tmp) / "lab.yaml"
        lab.write_text(text)
        procs = []
        for g in range(gateways):
            endpoint = ["--listen", f"tcp/127.0.0.1:{port}"] if g == 0 else \
                ["--listen", "tcp/127.0.0.1:0", "--connect", f"tcp/127.0.0.1:{port}"]
            cmd = [sys.executable, "-m", "host.cli", "agent", "--config", str(lab), "--gateway", str(g),
                   "--peers", str(gateways - 1), "--duration", str(duration), "--wait", "300",
                   "--out", str(Path(tmp) / f"{g}.json"), *endpoint]
            procs.append(subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                          text=True))
        try:
            for p in procs:
                _, err = p.communicate(timeout=3600)
                if p.returncode != 0:
                    raise RuntimeError(f"an agent process failed (exit {p.returncode}): {err[-2000:]}")
        finally:
            for p in procs:
                if p.poll() is None:
                    p.kill()
                    p.wait()
        results = [json.loads((Path(tmp) / f"{g}.json").read_text()) for g in range(gateways)]
    digests = {k: v for r in results for k, v in r["command_digest"].items()}
    return {"robots": n, "gateways": gateways, "processes": gateways, "clock": "lockstep",
            "radio": "emulated", "outcome": sorted({r["outcome"] for r in results}),
            "tick_compute_p99_ms": [round(r["summary"]["loop"]["tick_compute_p99_ms"], 3) for r in results],
            "neighbour_age_ms": {"p50": None, "p99": None}, "formation_error_rms_m": None,
            "overruns": int(sum(r["summary"]["loop"]["overruns"] for r in results)),
            "deliver_timeouts": int(sum(r["bus"]["deliver_timeouts"] for r in results)), "digest": "",
            "same_as_one_process": digests == reference}


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def several_processes(n: int, gateways: int, clock: str, duration: float) -> dict:
    parts = groups(n, gateways)
    port = _port()
    prefix = f"daftc_bench/{os.getpid()}/{clock}"
    with tempfile.TemporaryDirectory() as tmp:
        procs = []
        for g, robots in enumerate(parts):
            endpoint = ["--listen", f"tcp/127.0.0.1:{port}"] if g == 0 else \
                ["--listen", "tcp/127.0.0.1:0", "--connect", f"tcp/127.0.0.1:{port}"]
            cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", ",".join(map(str, robots)),
                   "--robots", str(n), "--peers", str(len(parts) - 1), "--clocks", clock,
                   "--duration", str(duration), "--prefix", prefix, "--out", str(Path(tmp) / f"{g}.json"),
                   *endpoint, *(["--no-express"] if not EXPRESS[0] else []),
                   *(["--deliver-at-end"] if AT_END[0] else [])]
            procs.append(subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True))
        try:
            for p in procs:  # each says "ready" once it sees every peer
                line = p.stdout.readline() if p.stdout else ""
                if line.strip() != "ready":
                    raise RuntimeError(f"a worker did not get ready (said {line!r})")
            start = time.time() + 0.5
            for p in procs:
                assert p.stdin is not None
                p.stdin.write(f"{start!r}\n")
                p.stdin.flush()
            for p in procs:
                if p.wait(timeout=1800) != 0:
                    raise RuntimeError(f"a worker failed (exit {p.returncode})")
        finally:
            for p in procs:
                if p.poll() is None:
                    p.kill()
                    p.wait()
        results = [json.loads((Path(tmp) / f"{g}.json").read_text()) for g in range(len(parts))]
    return _summary(results, n, gateways, len(parts), clock)


def worker(args: argparse.Namespace) -> int:
    """One process of several_processes: open the bus, wait for the peers, say ready, wait for the
    start time on stdin, run, write the result."""
    from host.team.bus_zenoh import ZenohBus

    robots = [int(x) for x in args.worker.split(",")]
    team = list(range(1, args.robots + 1))
    clock = args.clocks
    bus = ZenohBus(team, listen=tuple(args.listen or ()), connect=tuple(args.connect or ()),
                   key_prefix=args.prefix, deliver_timeout_s=60.0,
                   lockstep_peers=args.peers if clock == "lockstep" else 0, trace=clock == "wall",
                   express=not args.no_express)
    try:
        if not bus.wait_peers(args.peers, 300.0):
            return 1
        group = GroupRun(team_config(args.robots), team, robots, bus, dt=DT, clock=clock,  # + warm-up
                         deliver_at="end" if args.deliver_at_end else "start")
        time.sleep(0.2)  # the peers' subscriptions settle
        print("ready", flush=True)
        start = float(sys.stdin.readline())
        res = group.run(args.duration, wall_start=start if clock == "wall" else None)
    finally:
        bus.close()
    Path(args.out).write_text(json.dumps(res.to_json()))
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=64)
    ap.add_argument("--gateways", type=int, default=4)
    ap.add_argument("--processes", default="1,4", help="comma list; >1 means one process per gateway")
    ap.add_argument("--clocks", default="lockstep,wall")
    ap.add_argument("--duration", type=float, default=2.0, help="simulated seconds per case")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--emulated", action="store_true",
                    help="also run the mission through the emulator's gateways (module docstring)")
    ap.add_argument("--no-express", action="store_true",
                    help="Zenoh publishers batched (express off): the A/B of the QoS choice")
    ap.add_argument("--deliver-at-end", action="store_true",
                    help="wall clock: deliver at each tick's end (the design before; an A/B)")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--peers", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--prefix", help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    ap.add_argument("--listen", action="append", help=argparse.SUPPRESS)
    ap.add_argument("--connect", action="append", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        return worker(args)
    EXPRESS[0] = not args.no_express
    AT_END[0] = args.deliver_at_end
    ref_before = reference_workload(repeats=3)
    cases = []
    lockstep_one: dict | None = None
    for clock in args.clocks.split(","):
        for procs in (int(x) for x in args.processes.split(",")):
            case = (one_process if procs == 1 else several_processes)(args.robots, args.gateways, clock,
                                                                      args.duration)
            if clock == "lockstep":
                if procs == 1:
                    lockstep_one = case
                elif lockstep_one is not None:
                    case["same_as_one_process"] = case["digest"] == lockstep_one["digest"]
            cases.append(case)
    if args.emulated:
        case, reference = through_gateways(args.robots, args.gateways, args.duration)
        cases.append(case)
        cases.append(agents_through_gateways(args.robots, args.gateways, args.duration, reference))
    ref_after = reference_workload(repeats=3)
    for c in cases:
        c.pop("digest")
    out = {"cases": cases, "reference": {"before": ref_before, "after": ref_after},
           "targets": {"neighbour_age_ms_p99_wall": 15.0, "overruns": 0}}
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"{'clock':9} {'procs':>5} {'robots':>6} {'gw':>3} {'tick p99 ms (per process)':>32} "
          f"{'age p50/p99 ms':>15} {'form. rms mm':>12} {'overruns':>8} {'same':>5}")
    for c in cases:
        p99 = ",".join(f"{v:.2f}" for v in c["tick_compute_p99_ms"])
        age = c["neighbour_age_ms"]
        same = c.get("same_as_one_process", "emulated radio" if c.get("radio") else "")
        ages = f"{age['p50']:>6.2f}/{age['p99']:<8.2f}" if age["p50"] is not None else f"{'-':>15}"
        rms = c["formation_error_rms_m"]
        rms_text = f"{rms * 1e3:>12.3f}" if rms is not None else f"{'-':>12}"
        print(f"{c['clock']:9} {c['processes']:>5} {c['robots']:>6} {c['gateways']:>3} {p99:>32} "
              f"{ages} {rms_text} "
              f"{c['overruns']:>8} {same!s:>5}")
    print(f"reference workload: {ref_before['reference_ms']:.0f} ms before, "
          f"{ref_after['reference_ms']:.0f} ms after the cases (median of {ref_before['repeats']}; "
          "bench/reference.py)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
