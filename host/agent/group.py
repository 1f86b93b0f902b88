"""Run one group of agents: a TeamController for some robots of a team, its world, the team bus.

    result = run_group(cfg, team=[1, 2, 3, 4], robots=[3, 4], bus=bus, duration=10.0)

The controller runs the agents of ``robots`` (host.team.controller.TeamController's ``team``: the
graph, the members and the formation slots are the whole team's); the other robots' agents run in
other processes and reach these ones only through ``bus`` (host.team.bus_zenoh.ZenohBus with
``lockstep_peers``: lockstep across processes).  The robots are simulated here, each on its own
(host.agent.world), so a split team sees what the whole one sees.

Clocks: ``lockstep`` (default) ticks as fast as the bus lets it, in simulated time, and is
deterministic; ``wall`` ticks every ``dt`` of wall time from ``wall_start`` (time.time(), shared by
the processes of a mission so that their ticks line up), and counts an overrun for each tick that
starts more than one period late or computes (its deliver included) for longer than one period.
In wall clock the bus delivers at the start of each tick, after the wait for it, not at the end
of the previous one (so a peer's message that lands meanwhile is read one period old), and
:class:`GroupRun` builds and warms up before the shared start (docs/architecture.md, "Wall clock:
where a neighbour's age comes from").
"""

from __future__ import annotations

import gc
import hashlib
import math
import struct
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from host.agent.world import GroupWorld, WorldFault
from host.control.formation import robot_reference
from host.errors import TeamError
from host.team.bus import InProcessBus, TeamBus
from host.team.config import TeamControllerConfig
from host.team.controller import TeamController

CLOCKS = ("lockstep", "wall")
_CMD = struct.Struct("<HhhBd")  # robot, duty_right, duty_left, enable, ζ̂: one robot's tick in the digest


@dataclass
class GroupResult:
    """What a group did.  Per robot: ``digest`` (sha256 over every tick's COMMAND and ζ̂: equal
    digests, equal runs), ``final_pose`` (x, y, φ) and ``deviation`` (T, 2): position minus its
    reference per tick (the formation error of a pair is the distance between their deviations).
    ``tick_compute_ms`` (T,) each tick's compute without the bus's deliver (``deliver_ms``, the wait
    for the peers in lockstep); ``neighbour_age_ms``: the ages of the neighbour
    errors the agents read (one per agent, neighbour and tick)."""

    robots: list[int]
    team: list[int]
    clock: str
    ticks: int
    digest: dict[int, str]
    final_pose: dict[int, tuple[float, float, float]]
    deviation: dict[int, list[tuple[float, float]]]
    excluded: dict[int, bool]
    tick_compute_ms: list[float] = field(default_factory=list)
    neighbour_age_ms: list[float] = field(default_factory=list)
    overruns: int = 0
    bus: dict[str, int] = field(default_factory=dict)
    deliver_ms: list[float] = field(default_factory=list)  # (T,) each tick's bus deliver (lockstep: the wait)
    stages: dict[str, Any] = field(default_factory=dict)  # wall: the age's stages (_stages)
    cpu_ms_per_tick: dict[str, float] = field(default_factory=dict)  # {process, main_thread}

    def to_json(self) -> dict[str, Any]:
        return {"robots": self.robots, "team": self.team, "clock": self.clock, "ticks": self.ticks,
                "digest": {str(r): d for r, d in self.digest.items()},
                "final_pose": {str(r): list(p) for r, p in self.final_pose.items()},
                "deviation": {str(r): [list(v) for v in d] for r, d in self.deviation.items()},
                "excluded": {str(r): e for r, e in self.excluded.items()},
                "tick_compute_ms": self.tick_compute_ms, "neighbour_age_ms": self.neighbour_age_ms,
                "overruns": self.overruns, "bus": self.bus, "deliver_ms": self.deliver_ms,
                "stages": self.stages, "cpu_ms_per_tick": self.cpu_ms_per_tick}


def run_group(cfg: TeamControllerConfig, team: Sequence[int], robots: Sequence[int], bus: TeamBus, *,
              duration: float, dt: float = 0.01, seed: int = 1, faults: Sequence[WorldFault] = (),
              clock: str = "lockstep", wall_start: float | None = None, agents: str = "auto") -> GroupResult:
    """Run ``robots``' agents of ``team`` for ``duration`` s (module docstring)."""
    return GroupRun(cfg, team, robots, bus, dt=dt, seed=seed, faults=faults, clock=clock,
                    agents=agents).run(duration, wall_start)


class GroupRun:
    """:func:`run_group` in two steps: build (the controller, the world; with ``clock="wall"`` also a
    warm-up on a throwaway controller, so that the first ticks pay no first-use costs: kernel loads,
    self-checks, lazy imports), then :meth:`run` (a process of a mission builds before it says it is
    ready, and runs from the shared start)."""

    def __init__(self, cfg: TeamControllerConfig, team: Sequence[int], robots: Sequence[int], bus: TeamBus, *,
                 dt: float = 0.01, seed: int = 1, faults: Sequence[WorldFault] = (), clock: str = "lockstep",
                 agents: str = "auto", deliver_at: str = "start") -> None:
        if clock not in CLOCKS:
            raise TeamError(f"clock must be one of {', '.join(CLOCKS)}, got {clock!r}")
        self.cfg, self.team, self.bus, self.dt, self.clock = cfg, list(team), bus, dt, clock
        self.seed, self.faults = seed, list(faults)
        if deliver_at not in ("start", "end"):
            raise TeamError(f"deliver_at must be start or end, got {deliver_at!r}")
        # wall clock: "start" (the design) or "end" (the controller's own deliver, as before: the
        # A/B of bench/scale.py --deliver-at-end); lockstep always delivers at the end (clock marks)
        self.early = clock == "wall" and deliver_at == "start"
        if clock == "wall":
            _warm_up(cfg, self.team, list(robots), dt, seed, agents)
        self.ctl = ctl = TeamController(list(robots), cfg, bus=bus, agents=agents, team=list(team))
        self.world = _world(ctl, cfg, seed, self.faults)

    def run(self, duration: float, wall_start: float | None = None) -> GroupResult:
        if not (duration > 0 and math.isfinite(duration)):
            raise TeamError(f"duration must be a positive number of seconds, got {duration!r}")
        ctl, world, bus, dt, clock = self.ctl, self.world, self.bus, self.dt, self.clock
        n_ticks = round(duration / dt)
        digests = {r: hashlib.sha256() for r in ctl.robots}
        deviation: dict[int, list[tuple[float, float]]] = {r: [] for r in ctl.robots}
        compute: list[float] = []
        deliver_ms: list[float] = []
        ages: list[float] = []
        late_ms: list[float] = []  # wall: how late each tick woke (its start minus its due time)
        overruns = 0
        rows = [bus.position[r] for r in ctl.robots]
        nb_cols = [[bus.position[j] for j in ctl.graph.weights[r]] for r in ctl.robots]
        waited: list[float] = []  # the time each deliver spent (waiting for the peers in lockstep)
        deliver = bus.deliver

        def timed_deliver() -> None:
            d0 = time.perf_counter()
            deliver()
            waited.append(time.perf_counter() - d0)

        # lockstep: the controller's own deliver at the end of its tick (the lockstep's clock mark);
        # wall: the deliver moves to the start of the next tick, after the wait for its due time, so
        # a peer's message that lands while this process sleeps is read in the tick it was meant for
        # (docs/architecture.md, "Wall clock: where a neighbour's age comes from"); the tick's own
        # deliver does nothing
        early = self.early
        bus.deliver = _no_deliver if early else timed_deliver  # type: ignore[method-assign]
        gc.collect()
        gc.freeze()  # what exists now lives to the end: out of the collector's scans during the ticks
        start = wall_start if wall_start is not None else time.time()
        cpu0, main0 = time.process_time(), time.thread_time()
        try:
            for k in range(1, n_ticks + 1):
                t = ctl.t + dt
                over = False
                d0 = time.perf_counter()
                if clock == "wall":
                    due = start + k * dt  # controller time t = k·dt is wall time since the start
                    late = time.time() - due
                    if late < 0:
                        time.sleep(-late)
                        late = time.time() - due
                    late_ms.append(late * 1e3)
                    over = late > dt
                    d0 = time.perf_counter()
                    if early:
                        timed_deliver()  # the newest messages, at the latest moment before they are read
                meas = world.measure(t)
                before = {r: (st.x, st.y) for r, st in world.states.items()}
                # the ages of the neighbour errors the agents read in this tick, at the reading time:
                # simulated in lockstep (what the previous tick's deliver brought), the shared wall
                # clock in wall (a sample time t' is wall time start + t' there)
                now = t if clock == "lockstep" else time.time() - start
                times = bus.mailbox_times()
                for row, cols in zip(rows, nb_cols, strict=True):
                    for c in cols:
                        sample = times[row, c]
                        if not math.isnan(sample):
                            ages.append((now - sample) * 1e3)
                c0 = time.perf_counter()
                cmds = ctl.tick(meas, dt)
                c1 = time.perf_counter()
                if not early:
                    wait = waited[-1] if waited else 0.0
                    compute.append((c1 - c0 - wait) * 1e3)  # the tick's own work, without the wait
                else:
                    wait = waited[-1]
                    compute.append((c1 - c0) * 1e3)
                deliver_ms.append(wait * 1e3)
                if over or (clock == "wall" and c1 - d0 > dt):
                    overruns += 1  # a tick counts once, late or long (its deliver + its compute)
                world.step(cmds, t, dt)
                for r in ctl.robots:
                    c = cmds[r]
                    d = ctl.diagnostics[r]
                    digests[r].update(_CMD.pack(r, c.duty_right, c.duty_left, int(c.enable),
                                                float(d.diagnosis.zeta)))
                    s = d.status
                    if s is not None and s.reference is not None:
                        x, y = before[r]
                        deviation[r].append((x - s.reference.x, y - s.reference.y))
                    else:
                        deviation[r].append((math.nan, math.nan))
        finally:
            bus.deliver = deliver  # type: ignore[method-assign]
            gc.unfreeze()
        # CPU time per tick (ms; wall-independent, so comparable under load): the whole process (the
        # bus's transport threads included) and this thread alone
        cpu = {"process": round((time.process_time() - cpu0) * 1e3 / n_ticks, 4),
               "main_thread": round((time.thread_time() - main0) * 1e3 / n_ticks, 4)}
        return GroupResult(list(ctl.robots), self.team, clock, n_ticks,
                           {r: h.hexdigest() for r, h in digests.items()},
                           {r: (st.x, st.y, st.phi) for r, st in world.states.items()}, deviation,
                           {r: bool(ctl.agents[r].excluded) for r in ctl.robots}, compute, ages, overruns,
                           bus.stats(), deliver_ms, _stages(bus, start, late_ms), cpu)


def _no_deliver() -> None:
    """The controller's end-of-tick deliver in wall clock (GroupRun.run delivers at the tick's start)."""


def _world(ctl: TeamController, cfg: TeamControllerConfig, seed: int,
           faults: Sequence[WorldFault]) -> GroupWorld:
    starts = {}
    for r in ctl.robots:
        ref = robot_reference(ctl.path, 0.0, 1.0, ctl.agents[r].offset())
        starts[r] = (ref.x, ref.y, ref.phi)
    ekf = cfg.estimator.ekf
    return GroupWorld(ctl.robots, starts, seed, (math.sqrt(ekf.r_xy), math.sqrt(ekf.r_phi)), faults)


WARM_UP_TICKS = 30


def _warm_up(cfg: TeamControllerConfig, team: list[int], robots: list[int], dt: float, seed: int,
             agents: str) -> None:
    """Tick a throwaway controller of the same robots on its own in-process bus (nothing of it is
    kept), so the real one's first ticks pay no first-use costs."""
    bus = InProcessBus(team)
    ctl = TeamController(robots, cfg, bus=bus, agents=agents, team=team)
    world = _world(ctl, cfg, seed, ())
    for _ in range(WARM_UP_TICKS):
        t = ctl.t + dt
        cmds = ctl.tick(world.measure(t), dt)
        world.step(cmds, t, dt)
    bus.close()


def percentiles(values: list[float]) -> dict[str, float | None]:
    """{p50, p99, n} of the finite ``values`` (None when there are none)."""
    v = np.asarray([x for x in values if math.isfinite(x)], dtype=float)
    if not v.size:
        return {"p50": None, "p99": None, "n": 0}
    return {"p50": round(float(np.percentile(v, 50)), 3), "p99": round(float(np.percentile(v, 99)), 3),
            "n": int(v.size)}


def _stages(bus: TeamBus, start: float, late_ms: list[float]) -> dict[str, Any]:
    """Wall clock: where a neighbour message's age comes from, per stage, in ms after its tick's due
    time (a sample time t' is due at wall time start + t'): ``tick_late_ms`` how late this
    process's ticks woke; with a traced Zenoh bus, ``publish_ms`` when this process put its
    messages, ``receive_ms`` when another process's messages reached this one (its Zenoh callback).
    Raw values; the bench gives percentiles."""
    out: dict[str, Any] = {"tick_late_ms": late_ms}
    tx, rx = getattr(bus, "trace_tx", None), getattr(bus, "trace_rx", None)
    if tx is not None and rx is not None:
        out["publish_ms"] = [(w - start - t) * 1e3 for t, w in tx]
        out["receive_ms"] = [(w - start - t) * 1e3 for t, w in rx]
    return out


def formation_error_rms(deviations: dict[int, np.ndarray], settle_ticks: int = 0) -> float:
    """RMS over ticks of the largest pairwise formation error (m): per tick, the largest distance
    between two robots' deviations (T, 2) each; NaN rows (not a member) left out."""
    d = np.stack([np.asarray(v, dtype=float) for v in deviations.values()], axis=1)  # (T, N, 2)
    d = d[settle_ticks:]
    worst = []
    for row in d:
        ok = row[~np.isnan(row).any(axis=1)]
        if len(ok) < 2:
            continue
        diff = ok[:, None, :] - ok[None, :, :]
        worst.append(float(np.sqrt((diff**2).sum(axis=2)).max()))
    return float(np.sqrt(np.mean(np.square(worst)))) if worst else 0.0
