"""The agents that share a process, batched: B robots' agents as one struct of arrays.

:class:`AgentBatch` runs, per tick, what every :class:`host.team.agent.RobotAgent` of the process
would run (read that module for the team rules; this one implements the same rules, not new ones),
with the numeric control law of all its robots at once (host.control.batch); each agent's view of
the team (NR_i and the ζ_j it received) is a row of (B, T) arrays, and the event-driven rest of the
team logic (members, graph neighbours, formation slots) runs per robot in Python only on the rows
whose health view changed or that a severe fault excludes.  The numeric law runs in one call of
the compiled kernel (host.team.batch_kernel) when it loads, else as numpy (host.control.batch;
``DAFTC_AGENTS=numpy``).  TeamController (host.team.controller) runs the batch for every team when
the kernel loads, else for teams of 8 robots or more; ``agents="per-agent"`` (or
``DAFTC_AGENTS=per-agent``) runs the plain RobotAgent objects instead, the reference it is tested
against (tests/controller/test_batch_equivalence.py, test_batch_paper_mission.py: the same
commands, statuses and messages, bit for bit, over whole missions).

The coupling stays message-only.  Each agent publishes its (e_i, ζ_i, NR_i) on the bus, and reads
only what the bus delivered to it: its own status events and its own error mailbox, whose entries
come only from the neighbours it subscribed to.  The e_i of the batch go out as one
:class:`host.team.messages.ErrorBatch` (one message per agent to the bus's routing and ``drop``);
a bus with ``mailbox_arrays`` and ``status_round`` (host.team.bus.InProcessBus) hands each agent
its own mailbox row and the status messages delivered to it as arrays; any other bus (the Bus
protocol alone) gets single messages, is read per agent, and each agent keeps a
host.team.health.TeamView.

Measured (bench/controller.py --compare-agents, loaded 2-core VM, whole tick): with the compiled
law as fast as the per-agent agents at 4 robots, 1.25x faster at 16 and 1.6-1.7x at 64; with the
numpy law 1.15-1.2x slower than the compiled one at 4 robots, 1.1x at 64 (docs/timing.md).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from math import copysign
from operator import is_not

import numpy as np

from host.control.batch import PathArrays, SmcBank, duty_bounds, kanayama, references, wheel_speeds
from host.control.dynamics import WheelDynamics
from host.control.formation import RobotReference, assign_offset
from host.control.motor_model import WheelParams
from host.control.trajectory import TeamPath
from host.errors import TeamError
from host.estimation.estimator import LEFT_WHEEL, RIGHT_WHEEL, Diagnosis
from host.estimation.severity import Severity
from host.team import batch_kernel
from host.team.agent import AgentStatus
from host.team.bus import Bus, TeamBus
from host.team.config import TeamControllerConfig
from host.team.graph import TeamGraph
from host.team.health import TeamView
from host.team.messages import ErrorBatch, ErrorMessage, StatusMessage
from host.team.neighbours import NeighbourWeights, message_weight

_WHEELS = np.array([RIGHT_WHEEL, LEFT_WHEEL])  # (2,) the isolation whose θ̂ column 0, 1 uses
#: the batch's own arrays the compiled law reads, bound by name (host.team.batch_kernel.SLOTS)
_LAW_ARRAYS = ("off_from", "off_to", "blend_start", "int_e", "int_g", "prev_ref", "has_prev", "mb_values",
               "recv", "wheel", "nb_cols", "nb_w", "nb_real")
LAWS = ("auto", "numpy")  # AgentBatch(law=...): compiled when it loads (host.team.batch_kernel), or numpy
STATUS_ROWS_IN_PYTHON = 16  # batches up to this many agents apply a status round in Python


class AgentBatch:
    """The agents of ``robots`` (the rows, in this order) in a team of ``team``; see the module
    docstring.  Per-robot state: path clock s and rate (B,), offsets (B, 2), SMC (host.control.batch.SmcBank),
    last COMMAND duties (B, 2); team logic state in lists of length B."""

    def __init__(self, robots: Sequence[int], team: Sequence[int], cfg: TeamControllerConfig, bus: Bus,
                 path: TeamPath, graph: TeamGraph, law: str = "auto",
                 wheel_params: Mapping[int, WheelParams] | None = None) -> None:
        if law not in LAWS:
            raise TeamError(f"law must be one of {', '.join(LAWS)}, got {law!r}")
        self.robots = list(robots)
        n = self.n = len(self.robots)
        self.cfg = cfg
        self.bus = bus
        self.path = path
        self.graph = graph
        # the SMC's inverse motor model: each calibrated robot's own wheels (host.calibrate), else nominal
        self.smc = SmcBank(n, cfg.smc, WheelDynamics.from_config(cfg.robot), cfg.robot.motor,
                           [(wheel_params or {}).get(r) for r in self.robots])
        self.team = sorted(team)
        self._round = getattr(bus, "status_round", None)  # the fast status path, if the bus has it
        if self._round is None:  # each agent's TeamView takes its status events (the Bus protocol)
            self.views: list[TeamView] | None = [TeamView(r, team) for r in self.robots]
        else:  # the same views as arrays: row k is agent k's health vector and ζ per team member
            self.views = None
            self.health = np.ones((n, len(self.team)), dtype=np.int64)  # (B, T)
            self.zeta = np.zeros((n, len(self.team)))  # (B, T)
            col = {r: j for j, r in enumerate(self.team)}
            pos = bus.position  # type: ignore[attr-defined]
            self._team_col = np.full(len(pos), -1)  # bus row -> team column (-1: not in the team)
            for r, k in pos.items():
                self._team_col[k] = col.get(r, -1)
            self._bus_rows = np.array([pos[r] for r in self.robots])  # (B,) each agent's row on the bus
        self.s = np.zeros(n)  # (B,) path clocks
        self.rate = np.ones(n)  # (B,) their rates ds/dt
        self._ones = np.ones(n)  # copied for an all-1 rate
        self.zeta_team = [0.0] * n  # each agent's view.zeta_team
        self.tick_no = 0
        self.t = 0.0
        self.excluded = [False] * n
        self.unreachable = [False] * n
        self.hold = [False] * n
        self.last_duty = np.zeros((n, 2), dtype=np.int64)  # (B, 2) the last COMMAND's duties, 0 if disabled
        everyone = tuple(sorted(team))
        self.members: list[tuple[int, ...]] = [everyone] * n
        self.neighbours = [graph.neighbours(r, everyone) for r in self.robots]
        self.offset_from = np.array([assign_offset(cfg.formation, everyone, r) for r in self.robots],
                                    dtype=float).reshape(n, 2)  # (B, 2)
        self.offset_to = self.offset_from.copy()  # (B, 2)
        self.blend_start = np.zeros(n)  # (B,)
        self._sent_zeta = [0.0] * n  # (B,) ζ of the last status sent
        self._sent_health = [0] * n  # (B,) its health bit
        self._sent_tick = [0] * n  # (B,) its tick
        self._has_sent = [False] * n  # (B,) whether one was sent at all
        for r in self.robots:
            bus.subscribe_errors(r, graph.neighbours(r, team))
        self.status: list[AgentStatus | None] = [None] * n
        self.nr = [tuple(self._health_vector(k)) for k in range(n)]
        self._arrays = getattr(bus, "mailbox_arrays", None)  # the fast read path, if the bus has it
        if not hasattr(bus, "mailbox_times"):
            self._arrays = None
        self._ages = NeighbourWeights(bus, cfg.team) if self._arrays is not None else None
        if self._arrays is not None:
            pos = bus.position  # type: ignore[attr-defined]
            self._recv = np.array([pos[r] for r in self.robots])  # (B,) each agent's mailbox row
            self._position = pos
        self._neighbour_arrays()
        self.agents = {r: BatchAgent(self, k) for k, r in enumerate(self.robots)}
        # the control law: compiled (host.team.batch_kernel; it reads the mailboxes as arrays) or numpy
        lib = batch_kernel.load() if law == "auto" and self._arrays is not None else None
        self._law = None if lib is None else batch_kernel.TeamLaw(lib, cfg, n)
        self.law = "compiled" if self._law is not None else "numpy"
        self._law_bound: tuple[np.ndarray | None, ...] = (None,) * len(_LAW_ARRAYS)  # last bound to the law

    # -- the team logic, per agent (host.team.agent.RobotAgent's, row k) ------------------------------

    def offset(self, k: int) -> tuple[float, float]:
        """Row k's formation offset (forward, left), blended after a change (RobotAgent.offset)."""
        T = self.cfg.formation.transition_time
        w = 1.0 if T <= 0 else min(max((self.t - float(self.blend_start[k])) / T, 0.0), 1.0)
        a, b = self.offset_from[k].tolist(), self.offset_to[k].tolist()
        return a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1])

    def _offsets(self) -> np.ndarray:
        """Every row's offset, (B, 2): :meth:`offset` as arrays."""
        T = self.cfg.formation.transition_time
        w = np.ones(self.n) if T <= 0 else np.minimum(np.maximum((self.t - self.blend_start) / T, 0.0), 1.0)
        a, b = self.offset_from, self.offset_to
        return a + w[:, None] * (b - a)

    def _healthy(self, k: int) -> list[int]:
        """Row k's view: the team members it holds healthy (TeamView.healthy)."""
        if self.views is not None:
            return self.views[k].healthy()
        return [r for r, h in zip(self.team, self.health[k].tolist(), strict=True) if h == 1]

    def _health_vector(self, k: int) -> list[int]:
        """Row k's NR_i in id order of the other robots (TeamView.health_vector)."""
        if self.views is not None:
            return self.views[k].health_vector()
        owner = self.robots[k]
        return [h for r, h in zip(self.team, self.health[k].tolist(), strict=True) if r != owner]

    def _apply_status_round(self) -> list[bool]:
        """TeamView.apply on every row from the bus's status round (the arrays path): returns, per
        row, whether a health bit changed; updates the rows' ζ_team where events came."""
        msgs, got = self._round()  # type: ignore[misc]
        n = self.n
        if not msgs:
            return [False] * n
        cols = self._team_col[[self.bus.position[m.sender] for m in msgs]]  # type: ignore[attr-defined]
        mine = cols >= 0  # TeamView ignores senders outside the team
        # (M, B) which agents got each message
        got_rows = np.ones((len(msgs), n), dtype=bool) if got is None else got[:, self._bus_rows]
        got_rows &= mine[:, None]
        h = np.array([m.health for m in msgs])
        z = np.array([m.zeta for m in msgs], dtype=float)
        changed = np.zeros(n, dtype=bool)
        if len(set(cols[mine].tolist())) == int(mine.sum()):  # each sender once: all at once
            c = cols[mine]
            g = got_rows[mine].T  # (B, M')
            old = self.health[:, c]
            new = np.where(g, h[mine], old)
            changed = (new != old).any(axis=1)
            self.health[:, c] = new
            self.zeta[:, c] = np.where(g, z[mine], self.zeta[:, c])
        else:  # a sender twice in one round: one message after the other, as TeamView does
            for i in np.nonzero(mine)[0].tolist():
                rows, c = got_rows[i], cols[i]
                changed[rows] |= self.health[rows, c] != h[i]
                self.health[rows, c] = h[i]
                self.zeta[rows, c] = z[i]
        touched = got_rows.any(axis=0)
        if touched.any():  # ζ_team = max ζ over the healthy (0 with none): what TeamView keeps
            zt = np.max(np.where(self.health == 1, self.zeta, 0.0), axis=1, initial=0.0).tolist()
            for k in np.nonzero(touched)[0].tolist():
                self.zeta_team[k] = zt[k]
        return changed.tolist()

    def _apply_status_round_rows(self) -> list[bool]:
        """:meth:`_apply_status_round` as Python over the (message, agent) pairs (small rounds: the
        status refresh every ``team.status_period`` ticks makes a round of B messages, and that tick's
        two dozen numpy calls on (B, T) arrays set the tick's p99): each message in order, as TeamView
        applies them, which is what the array version computes (one message after the other when a
        sender repeats; at once, the same values, when none does); ζ_team with the same numpy max."""
        msgs, got = self._round()  # type: ignore[misc]
        n = self.n
        if not msgs:
            return [False] * n
        pos, team_col = self.bus.position, self._team_col.tolist()  # type: ignore[attr-defined]
        cols = [team_col[pos[m.sender]] for m in msgs]
        got_rows = None if got is None else got[:, self._bus_rows].tolist()  # (M, B) lists
        health, zeta = self.health.tolist(), self.zeta.tolist()
        changed = [False] * n
        touched = [False] * n
        dirty = False  # some cell's value (bits: ζ −0.0 is not 0.0) changed
        for i, (m, c) in enumerate(zip(msgs, cols, strict=True)):
            if c < 0:  # TeamView ignores senders outside the team
                continue
            h, z = int(m.health), float(m.zeta)
            sign = copysign(1.0, z)
            rows = range(n) if got_rows is None else [k for k, g in enumerate(got_rows[i]) if g]
            for k in rows:
                hk, zk = health[k], zeta[k]
                if hk[c] != h:
                    changed[k] = dirty = True
                    hk[c] = h
                if zk[c] != z or copysign(1.0, zk[c]) != sign:
                    zk[c] = z
                    dirty = True
                touched[k] = True
        if dirty:
            self.health[...] = health
            self.zeta[...] = zeta
            # ζ_team = max ζ over the healthy (0 with none): what TeamView keeps (the array version's max)
            zt = np.max(np.where(self.health == 1, self.zeta, 0.0), axis=1, initial=0.0).tolist()
            for k in range(n):
                if touched[k]:
                    self.zeta_team[k] = zt[k]
        # not dirty (the status refresh: the same values again): ζ_team of every row is already that max
        # of its unchanged views (each row's ζ_team was set from them when they last changed; 0 at start)
        return changed

    def update_members(self, k: int) -> None:
        robot = self.robots[k]
        others = [r for r in self._healthy(k) if r != robot]
        out = self.excluded[k] or self.unreachable[k]
        members = tuple(sorted(others + ([] if out else [robot])))
        if members != self.members[k]:
            if not out:
                self.offset_from[k] = self.offset(k)
                self.offset_to[k] = assign_offset(self.cfg.formation, members, robot)
                self.blend_start[k] = self.t
            self.members[k] = members
            self.neighbours[k] = self.graph.neighbours(robot, members)
            self._neighbour_arrays()

    def _neighbour_arrays(self) -> None:
        """Each row's neighbours as arrays padded to the largest degree D: sender ids, mailbox
        columns and a_ij (0 where padded), each (B, D), in the order RobotAgent sums them."""
        deg = max((len(nb) for nb in self.neighbours), default=0)
        self._nb_ids = [list(nb) for nb in self.neighbours]
        w = np.zeros((self.n, deg))
        cols = np.zeros((self.n, deg), dtype=np.int64)
        for k, nb in enumerate(self.neighbours):
            for d, (j, a) in enumerate(nb.items()):
                w[k, d] = a
                if self._arrays is not None:
                    cols[k, d] = self._position[j]
        self._nb_w, self._nb_cols = w, cols
        self._nb_real = np.arange(deg)[None, :] < np.array([len(nb) for nb in self.neighbours])[:, None]

    def readmit(self, k: int) -> None:
        self.excluded[k] = False
        self.smc.reset(k)
        self.update_members(k)

    def set_unreachable(self, k: int, unreachable: bool) -> None:
        if unreachable != self.unreachable[k]:
            self.unreachable[k] = unreachable
            self.smc.reset(k)
            self.update_members(k)

    def set_hold(self, k: int, hold: bool) -> None:
        if hold != self.hold[k]:
            self.hold[k] = hold
            self.smc.reset(k)

    def _publish_statuses(self, zeta: list[float], health: list[int]) -> None:
        """Each row's status message when RobotAgent would send it: the first, a change of health, a
        move of ζ by the quantum or to/from 0, or the refresh period (zeta, health: (B,) each).
        Plain Python over the rows, RobotAgent._publish_status's test on the same floats (a
        dozen numpy calls cost more than this loop up to ~64 rows)."""
        team = self.cfg.team
        tick, period, quantum = self.tick_no, team.status_period, team.zeta_quantum
        sz, sh, st, has = self._sent_zeta, self._sent_health, self._sent_tick, self._has_sent
        publish, robots = self.bus.publish, self.robots
        now: float | None = None
        for k, (z, h) in enumerate(zip(zeta, health, strict=True)):
            if (not has[k] or tick - st[k] >= period or h != sh[k] or abs(z - sz[k]) >= quantum
                    or (z == 0.0) != (sz[k] == 0.0)):
                if now is None:  # stamped here with the bus clock's now, what publish would stamp: the
                    # bus then keeps this object instead of building a stamped copy at delivery
                    t = self.bus.now() if isinstance(self.bus, TeamBus) else None
                    now = t if t is not None and math.isfinite(t) else math.nan
                publish(StatusMessage(robots[k], tick, z, h, None if now != now else now))
                sz[k], sh[k], st[k], has[k] = z, h, tick, True

    # -- the tick --------------------------------------------------------------------------------------

    def control(self, diags: Sequence[Diagnosis], eta_out: np.ndarray, dt: float,
                poses: np.ndarray, supply: np.ndarray, theta: np.ndarray | None = None
                ) -> tuple[np.ndarray, list[bool]]:
        """RobotAgent.control for every row: diags (B,) this tick's diagnoses, eta_out (B, 2) wheel
        speeds, poses (B, 3) the pose estimates carried to now, supply (B,) battery voltages, theta
        (B, 2) θ̂ of each row's isolated wheel and 1 elsewhere (None: taken from diags; the
        controller passes the same values from the estimator's arrays); returns the SMC duty
        fractions (B, 2) and the enable flags (B,)."""
        self.tick_no += 1
        self.t += dt
        views, robots, n = self.views, self.robots, self.n
        excluded, unreachable, hold = self.excluded, self.unreachable, self.hold
        severe = [d.severe_confirmed for d in diags]
        if views is None:  # the arrays path (small rounds as Python over the pairs: the same values)
            changed = (self._apply_status_round_rows() if n <= STATUS_ROWS_IN_PYTHON else
                       self._apply_status_round())
            if any(changed) or any(severe):
                for k in range(n):
                    if not excluded[k] and severe[k]:
                        excluded[k] = True
                        changed[k] = True
                    if changed[k]:
                        self.update_members(k)
                        self.nr[k] = tuple(self._health_vector(k))
        else:  # each agent's TeamView, from its status events
            status_events = self.bus.status_events
            events = [status_events(r) for r in robots]
            if any(events) or any(severe):  # the team logic, on the rows that have something to do
                for k in range(n):
                    ev = events[k]
                    changed_k = views[k].apply(ev) if ev else False
                    if not excluded[k] and severe[k]:
                        excluded[k] = True
                        changed_k = True
                    if changed_k:
                        self.update_members(k)
                        self.nr[k] = tuple(views[k].health_vector())
                    if ev:
                        self.zeta_team[k] = views[k].zeta_team
        healthy = Severity.HEALTHY
        own_zeta = [d.zeta if d.severity != healthy else 0.0 for d in diags]
        out = [excluded[k] or unreachable[k] for k in range(n)]
        active = [k for k, d in enumerate(diags) if d.initialised and not (out[k] or hold[k])]
        zeta_team = self.zeta_team
        if any(zeta_team):  # a fault slows the team: rate = clip(1 − ζ_team, 0, 1)
            self.rate = rate = np.minimum(np.maximum(1.0 - np.array(zeta_team), 0.0), 1.0)
        else:  # every ζ_team 0: the clip of 1 − 0 is 1 (the same array, without the four calls)
            self.rate = rate = self._ones.copy()
        self.s = s = self.s + rate * (np.where(hold, 0.0, dt) if any(hold) else dt)
        duty = np.zeros((n, 2))
        e_all = np.zeros((n, 2))
        enable = [not o for o in out]
        s_list = s.tolist()
        status: list[AgentStatus | None] = self.status
        health = [0 if o else 1 for o in out]
        members, nr = self.members, self.nr
        if len(active) < n:
            zero = (0.0, 0.0)
            for k in range(n):
                status[k] = AgentStatus(excluded[k], members[k], nr[k], own_zeta[k], zeta_team[k], s_list[k],
                                        None, zero, zero, zero, zero, unreachable[k], hold[k])
        if active and self._law is not None:
            duty, e_all = self._compiled_law(active, diags, eta_out, dt, poses, supply, theta, s, status,
                                             members, nr, own_zeta, zeta_team, s_list)
            for k in active:
                health[k] = 1
        elif active:
            rows: np.ndarray | slice = slice(None) if len(active) == n else np.array(active)
            ref, eta_ref, e, gamma, torque, out_duty = self._control_law(rows, active, diags, eta_out, dt,
                                                                        poses, supply)
            duty[rows] = out_duty
            e_all[rows] = e
            refs = zip(ref.x.tolist(), ref.y.tolist(), ref.phi.tolist(), ref.v.tolist(), ref.omega.tolist(),
                       strict=True)
            for k, rr, er, ee, gg, tt in zip(active, refs, eta_ref.tolist(), e.tolist(), gamma.tolist(),
                                              torque.tolist(), strict=True):
                health[k] = 1
                status[k] = AgentStatus(False, members[k], nr[k], own_zeta[k], zeta_team[k], s_list[k],
                                        RobotReference(*rr), (er[0], er[1]), (ee[0], ee[1]), (gg[0], gg[1]),
                                        (tt[0], tt[1]))
        self._publish_statuses(own_zeta, health)
        if self._arrays is not None:
            self.bus.publish(ErrorBatch(tuple(robots), self.tick_no, e_all))
        else:
            for r, ee in zip(robots, e_all.tolist(), strict=True):
                self.bus.publish(ErrorMessage(r, self.tick_no, (ee[0], ee[1])))
        return duty, enable

    def _compiled_law(self, active: list[int], diags: Sequence[Diagnosis], eta_out: np.ndarray, dt: float,
                      poses: np.ndarray, supply: np.ndarray, theta: np.ndarray | None, s: np.ndarray,
                      status: list[AgentStatus | None], members: list[tuple[int, ...]],
                      nr: list[tuple[int, ...]], own_zeta: list[float], zeta_team: list[float],
                      s_list: list[float]) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_control_law` in one call of the compiled law (host.team.batch_kernel), and the
        active rows' statuses; returns the duties (B, 2) and errors e (B, 2) (0 on inactive rows)."""
        law = self._law
        assert law is not None and self._arrays is not None
        n = self.n
        every = len(active) == n
        if not every:
            law.out.fill(0.0)
        law.rows[:len(active)] = active
        s_rows = s_list if every else [s_list[k] for k in active]
        lo, hi = min(s_rows), max(s_rows)
        if lo == hi:  # every clock reads the same s (the normal case): one path sample for all
            p = self.path.sample(lo)
            law.path[0] = (p.x, p.y, p.dx, p.dy, p.ddx, p.ddy, p.psi, p.psi_rate, p.psi_acc)
        else:
            law.path[:len(active)] = [(p.x, p.y, p.dx, p.dy, p.ddx, p.ddy, p.psi, p.psi_rate, p.psi_acc)
                                      for p in (self.path.sample(v) for v in s_rows)]
        if theta is None:
            iso = np.array([d.isolated for d in diags])[:, None]
            theta = np.where(iso == _WHEELS, np.array([d.theta_tuple for d in diags]), 1.0)
        law.poses[...] = poses
        law.eta_out[...] = eta_out
        law.theta[...] = theta
        law.supply[...] = supply
        law.rate[...] = self.rate
        law.last_duty[...] = self.last_duty
        values, ticks, has = self._arrays()
        ages = self._ages
        if ages is not None:  # neighbour_weights() computed in C into the law's buffer: the same floats
            law.stage_mailbox_weights(self.bus.mailbox_times(), ticks, has, self.t,  # type: ignore[attr-defined]
                                      self.tick_no - 1 - ages.max_ticks, ages.full, ages.max_age)
        else:
            law.stage_weights(self.neighbour_weights())
        smc = self.smc
        arrays = (self.offset_from, self.offset_to, self.blend_start, smc.int_e, smc.int_g, smc.prev_ref,
                  smc.has_prev, values, self._recv, smc.wheel, self._nb_cols, self._nb_w, self._nb_real)
        if any(map(is_not, arrays, self._law_bound)):  # an array was replaced: (re)bind (TeamLaw.bind
            # rebinds only the slots whose array changed)
            bind = law.bind
            for name, a in zip(_LAW_ARRAYS, arrays, strict=True):
                bind(name, a)
            self._law_bound = arrays
        out = law.call(self.t, dt, len(active), lo != hi, values.shape[0], self._nb_w.shape[1])
        vals = out.tolist() if every else out[active].tolist()
        for k, v in zip(active, vals, strict=True):
            status[k] = AgentStatus(False, members[k], nr[k], own_zeta[k], zeta_team[k], s_list[k],
                                    RobotReference(v[0], v[1], v[2], v[3], v[4]), (v[5], v[6]), (v[7], v[8]),
                                    (v[9], v[10]), (v[11], v[12]))
        return out[:, 13:15].copy(), out[:, 7:9].copy()

    def neighbour_weights(self) -> np.ndarray:
        """The weight of every error-mailbox entry this tick, (R, R) [receiver row, sender row] on the
        bus, C-contiguous: the agents' rule 9 (host.team.agent) for which neighbour e_j count in γ_i
        and how much (0: left out; a_ij is multiplied by it).  Here: 1 for a delivered message at
        most ``team.message_max_age`` ticks old, else 0 (what :meth:`_gamma` and RobotAgent do);
        with the age-weighted rule (host.team.neighbours, once merged: ``self._ages``) its matrix."""
        ages = getattr(self, "_ages", None)
        if ages is not None:
            return ages.matrix(self.tick_no, self.t)
        _, ticks, has = self._arrays()  # type: ignore[misc]
        oldest = self.tick_no - 1 - self.cfg.team.message_max_age
        return np.where(has & (ticks >= oldest), 1.0, 0.0)

    def _path(self, s: np.ndarray) -> PathArrays:
        """The team path at each row's s (N,): floats when all agree, else (N,) arrays."""
        lo, hi = float(s.min()), float(s.max())
        if lo == hi:
            p = self.path.sample(lo)
            return PathArrays(p.x, p.y, p.dx, p.dy, p.ddx, p.ddy, p.psi, p.psi_rate, p.psi_acc,
                              math.cos(p.psi), math.sin(p.psi))
        ps = [self.path.sample(v) for v in s.tolist()]
        f = [np.array([getattr(p, name) for p in ps]) for name in
             ("x", "y", "dx", "dy", "ddx", "ddy", "psi", "psi_rate", "psi_acc")]
        return PathArrays(*f, np.cos(f[6]), np.sin(f[6]))

    def _control_law(self, rows: np.ndarray | slice, active: list[int], diags: Sequence[Diagnosis],
                     eta_out: np.ndarray, dt: float, poses: np.ndarray,
                     supply: np.ndarray) -> tuple:
        """Reference, tracker, γ and SMC of the active rows (N of them, ``rows`` indexes them)."""
        cfg = self.cfg
        off = self._offsets()[rows]
        ref = references(self._path(self.s[rows]), self.rate[rows], off[:, 0], off[:, 1])
        pose = poses[rows]
        v, w = kanayama(ref, pose[:, 0], pose[:, 1], pose[:, 2], cfg.tracker)
        wr, wl = wheel_speeds(v, w, cfg.robot.r, cfg.robot.L, cfg.tracker.wheel_speed_limit)
        eta_ref = np.stack((wr, wl), axis=1)  # (N, 2)
        eta = eta_out[rows]
        e = eta - eta_ref
        gamma = self._gamma(rows, active, e)
        # θ̂ of the isolated wheel, 1 elsewhere (N, 2)
        iso = np.array([diags[k].isolated for k in active])[:, None]
        theta = np.where(iso == _WHEELS, np.array([diags[k].theta_tuple for k in active]), 1.0)
        bounds = duty_bounds(self.last_duty[rows], cfg.smc.max_duty_step)
        out = self.smc.step(rows, eta, eta_ref, e, gamma, theta, dt, supply[rows], bounds)
        return ref, eta_ref, e, gamma, out.torque, out.duty

    def _gamma(self, rows: np.ndarray | slice, active: list[int], e: np.ndarray) -> np.ndarray:
        """γ_i = Σ_j a_ij (e_i − e_j) over each active row's neighbours' fresh messages, (N, 2),
        summed in the neighbours' order from 0 as RobotAgent does (so the same floats)."""
        w = self._nb_w[rows]  # (N, D)
        deg = w.shape[1]
        if self._arrays is not None:
            values = self._arrays()[0]
            recv = self._recv[rows][:, None]
            cols = self._nb_cols[rows]
            ej = values[recv, cols]  # (N, D, 2)
            aw = self._ages.matrix(self.tick_no, self.t)[recv, cols]  # (N, D) age weights (agent rule 9)
            ok = (aw > 0) & self._nb_real[rows]
            w = w * aw
        else:
            ej = np.zeros((len(active), deg, 2))
            ok = np.zeros((len(active), deg), dtype=bool)
            w = w.copy()
            for i, k in enumerate(active):
                inbox = self.bus.errors(self.robots[k])
                for d, j in enumerate(self._nb_ids[k]):
                    msg = inbox.get(j)
                    aw = 0.0 if msg is None else message_weight(msg.sample_time, msg.tick, self.tick_no,
                                                                self.t, self.cfg.team)
                    if aw:
                        ej[i, d] = msg.error
                        ok[i, d] = True
                        w[i, d] *= aw
        g = np.zeros_like(e)
        for d in range(deg):
            g = g + np.where(ok[:, d, None], w[:, d, None] * (e - ej[:, d]), 0.0)
        return g

    def commanded(self, duty: np.ndarray, enable: Sequence[bool]) -> None:
        """The COMMAND duties (B, 2) integers actually sent (RobotAgent.commanded for every row)."""
        self.last_duty = np.where(np.asarray(enable)[:, None], duty, 0)


class _RowClock:
    """Row k's path clock (host.control.trajectory.PathClock's s and rate)."""

    def __init__(self, batch: AgentBatch, k: int) -> None:
        self._b, self._k = batch, k

    @property
    def s(self) -> float:
        return float(self._b.s[self._k])

    @s.setter
    def s(self, value: float) -> None:
        self._b.s[self._k] = value

    @property
    def rate(self) -> float:
        return float(self._b.rate[self._k])


class BatchAgent:
    """One robot's agent in an :class:`AgentBatch`: RobotAgent's attributes and calls, on row k."""

    def __init__(self, batch: AgentBatch, k: int) -> None:
        self._b, self._k = batch, k
        self.robot = batch.robots[k]
        self.clock = _RowClock(batch, k)

    @property
    def excluded(self) -> bool:
        return self._b.excluded[self._k]

    @excluded.setter
    def excluded(self, value: bool) -> None:
        self._b.excluded[self._k] = value

    @property
    def unreachable(self) -> bool:
        return self._b.unreachable[self._k]

    @property
    def hold(self) -> bool:
        return self._b.hold[self._k]

    @property
    def members(self) -> tuple[int, ...]:
        return self._b.members[self._k]

    @property
    def _neighbours(self) -> dict[int, float]:
        return self._b.neighbours[self._k]

    @property
    def status(self) -> AgentStatus | None:
        return self._b.status[self._k]

    def offset(self) -> tuple[float, float]:
        return self._b.offset(self._k)

    def readmit(self) -> None:
        self._b.readmit(self._k)

    def set_unreachable(self, unreachable: bool) -> None:
        self._b.set_unreachable(self._k, unreachable)

    def set_hold(self, hold: bool) -> None:
        self._b.set_hold(self._k, hold)

    def rebase(self, s: float) -> None:
        self.clock.s = s
