"""One randomised collision run: the team controller in closed loop with sim_robot's physics.

:func:`generate_runs` draws every run of a campaign from one seed (``SeedSequence(seed).spawn(n)``,
run i from stream i, so a campaign is a pure function of (seed, n)); :func:`run_one` flies one run
with the safety filter on or off and measures the TRUE (emulated) centre distances.

A run: a team of n ~ U{4..16} robots in a grid formation (rows of up to 4 abreast, lateral and
row spacing S ~ U[0.33, 0.45] m; ``formation.plans`` for every member count, so an exclusion
re-shuffles the slots and robots cross each other's paths), on a line or a circle (r ~ U[1.5, 3]
m) at 0.12-0.2 m/s, for 8 s.  One or two faults on random robots and wheels, onsets ~ U[2, 0.6 T]:
abrupt LOCE ζ ~ U[0.3, 0.95] (partial or severe), a dead motor, or a motor stuck at a duty ~ U[-1,
1].  Noise: POSE σ_xy 5 mm × U[0.5, 2], σ_φ 0.01 rad × the same, encoder speeds σ 0.05-0.3 rad/s.
Link: per robot a Gilbert-Elliott channel (mean loss ≤ 15 %, bursts of 10-80 ms); a lost exchange
loses that tick's measurement AND that tick's command: the robot keeps applying its last command
until it is 100 ms old (the firmware's expiry), then stops (its failsafe).

The loop is the host's :class:`host.team.controller.TeamController` on the demo configuration's
estimator (host/demo.yaml), fed :class:`~host.team.controller.Measurement`s like the runtime does:
each sample reports the duty the robot applied and over which span (the rule of
host.runtime.input_gate.AppliedDuty), and passes the runtime's InputGate (after 5 ticks of unknown
input a robot's filters restart at its next measurement); without both, a command lost in a burst
looked like a fault to the estimator (15 healthy robots detected in the 6 quick runs without the
filter).  sim_robot.physics.step_robot moves the robots (faults through sim_robot.faults).  It skips the
protocol, gateway and radio timing of host.runtime.mission (which bench/fdi.py exercises) so that
50 runs of up to 16 robots fit a CI budget twice (with and without the filter).
"""

from __future__ import annotations

import math
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
TEAM_SIZES = (4, 16)
SPACING_RANGE = (0.33, 0.45)  # m
DURATION_S = 8.0
ONSET_FROM_S = 2.0  # onsets ~ U[ONSET_FROM_S, ONSET_UNTIL * duration]
ONSET_UNTIL = 0.6
ROW = 4  # robots abreast per row
EXPIRY_TICKS = 10  # the firmware's command expiry, 100 ms at 10 ms ticks


@dataclass(frozen=True)
class FaultDraw:
    robot: int
    wheel: str  # right | left
    kind: str  # loce | dead | stuck
    onset_s: float
    zeta: float = 0.0
    duty: float = 0.0


@dataclass(frozen=True)
class RunDraw:
    index: int
    seed: int
    n: int
    spacing: float
    path: str  # line | circle
    radius: float
    speed: float
    faults: tuple[FaultDraw, ...]
    pose_factor: float
    wheel_noise: float  # rad/s
    loss: tuple[tuple[float, float, float], ...]  # per robot (good-state loss, burst fraction, burst ms)
    duration_s: float = DURATION_S


def grid(m: int, spacing: float) -> list[list[float]]:
    """m (forward, left) slots: rows of up to ROW abreast, centred, rows ``spacing`` behind."""
    rows = math.ceil(m / ROW)
    out: list[list[float]] = []
    for k in range(m):
        row, col = divmod(k, ROW)
        in_row = min(ROW, m - row * ROW)
        left = (0.5 * (in_row - 1) - col) * spacing
        fwd = (0.5 * (rows - 1) - row) * spacing
        out.append([round(fwd, 6), round(left, 6)])
    return out


def generate_runs(seed: int, n_runs: int, duration_s: float = DURATION_S) -> list[RunDraw]:
    runs = []
    for i, ss in enumerate(np.random.SeedSequence(seed).spawn(n_runs)):
        rng = np.random.default_rng(ss)
        n = int(rng.integers(TEAM_SIZES[0], TEAM_SIZES[1] + 1))
        faults = []
        for _ in range(1 + int(rng.random() < 0.3)):
            robot = int(rng.integers(1, n + 1))
            wheel = "right" if rng.random() < 0.5 else "left"
            onset = round(float(rng.uniform(ONSET_FROM_S, max(ONSET_FROM_S, ONSET_UNTIL * duration_s))), 3)
            u = rng.random()
            if u < 0.55:
                zeta = round(float(rng.uniform(0.3, 0.95)), 3)
                faults.append(FaultDraw(robot, wheel, "loce", onset, zeta=zeta))
            elif u < 0.85:
                faults.append(FaultDraw(robot, wheel, "dead", onset, zeta=1.0))
            else:
                duty = round(float(rng.uniform(-1, 1)), 3)
                faults.append(FaultDraw(robot, wheel, "stuck", onset, duty=duty))
        loss = []
        for _ in range(n):
            mean = float(rng.uniform(0.0, 0.15))
            burst = float(rng.uniform(0.0, mean))
            good = max(0.0, (mean - burst) / (1.0 - burst))
            loss.append((good, burst, float(rng.uniform(10.0, 80.0))))
        runs.append(RunDraw(
            index=i, seed=int(rng.integers(0, 2**31 - 1)), n=n,
            spacing=round(float(rng.uniform(*SPACING_RANGE)), 3),
            path="circle" if rng.random() < 0.4 else "line",
            radius=round(float(rng.uniform(1.5, 3.0)), 3), speed=round(float(rng.uniform(0.12, 0.2)), 3),
            faults=tuple(faults), pose_factor=float(rng.uniform(0.5, 2.0)),
            wheel_noise=float(rng.uniform(0.05, 0.3)), loss=tuple(loss), duration_s=duration_s))
    return runs


def controller_config(draw: RunDraw, safety: bool) -> Any:
    """The TeamControllerConfig of one run: the demo's estimator, the run's path and formation."""
    from host.team.config import TeamControllerConfig

    demo = yaml.safe_load((ROOT / "host" / "demo.yaml").read_text(encoding="utf-8"))["controller"]
    demo["formation"] = {"plans": [grid(m, draw.spacing) for m in range(1, draw.n + 1)]}
    if draw.path == "line":
        demo["trajectory"] = {"kind": "line", "speed": draw.speed}
    else:
        demo["trajectory"] = {"kind": "circle", "speed": draw.speed, "radius": draw.radius + 2.0,
                              "x0": 0.0, "y0": draw.radius + 2.0, "start_angle": -math.pi / 2}
    demo["safety"] = {"enabled": safety}
    return TeamControllerConfig.from_dict(demo, where="controller")


@dataclass
class RunOutcome:
    index: int
    n: int
    safety: bool
    ok: bool = False
    error: str | None = None
    min_separation_m: float = math.inf
    collisions: int = 0  # pairs of robots that came closer than their radius sum
    below_d_min: int = 0  # pairs that came closer than d_min - 5 mm
    active_fraction: float = 0.0  # robot-ticks whose duties the filter changed / driven robot-ticks
    formation_sq: float = 0.0  # sum over ticks of the formation error squared (m²)
    formation_ticks: int = 0
    infeasible: int = 0
    # robots the estimator detected as faulty while they were healthy (no fault on them, or before its
    # onset), each counted once per run; their ids in false_alarm_robots
    false_alarms: int = 0
    false_alarm_robots: list[int] = field(default_factory=list)
    filter_ms: list[float] = field(default_factory=list)  # per tick, the filter's own time (ms)
    tick_ms: list[float] = field(default_factory=list)  # per tick, the whole controller tick (ms)
    wall_s: float = 0.0


def run_one(draw: RunDraw, safety: bool, qp_log: list[Any] | None = None) -> RunOutcome:
    """Fly one run; never raises (a failure is an outcome with ok False and the error).  With
    ``qp_log`` (a list) every QP the filter solves is appended to it (bench/safety_qp.py)."""
    t_wall = time.perf_counter()
    out = RunOutcome(draw.index, draw.n, safety)
    try:
        _fly(draw, safety, out, qp_log)
        out.ok = True
    except Exception as exc:  # a failed run is reported, never a crash of the campaign
        out.error = traceback.format_exception_only(type(exc), exc)[-1].strip() + f" (run {draw.index})"
    out.wall_s = time.perf_counter() - t_wall
    return out


def _fly(draw: RunDraw, safety: bool, out: RunOutcome, qp_log: list[Any] | None) -> None:
    from host.control.formation import robot_reference
    from host.runtime.input_gate import InputGate
    from host.team.controller import Measurement, TeamController
    from sim_robot.faults import Fault, FaultSchedule
    from sim_robot.physics import RobotParams, RobotState, step_robot

    cfg = controller_config(draw, safety)
    ids = list(range(1, draw.n + 1))
    ctl = TeamController(ids, cfg)
    params = RobotParams()
    rng = np.random.default_rng(draw.seed)
    sched = FaultSchedule(tuple(
        Fault(robot=f.robot, wheel=f.wheel, kind=f.kind, start=f.onset_s, loce=f.zeta, duty=f.duty)  # type: ignore[arg-type]
        for f in draw.faults))
    if ctl.safety is not None:
        ctl.safety.qp_log = qp_log
        inner = ctl.safety.step

        def timed_step(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            res = inner(*args, **kwargs)
            out.filter_ms.append((time.perf_counter() - t0) * 1e3)
            return res

        ctl.safety.step = timed_step  # type: ignore[method-assign]
    states: dict[int, RobotState] = {}
    for r in ids:
        ref = robot_reference(ctl.path, 0.0, 1.0, ctl.agents[r].offset())
        states[r] = RobotState(ref.x, ref.y, ref.phi, 0.0, 0.0)
    sxy, sphi = 0.005 * draw.pose_factor, 0.01 * draw.pose_factor
    applied = {r: (0.0, 0.0) for r in ids}
    age = dict.fromkeys(ids, 0)  # ticks since the applied command was received
    # the last command each robot received and when (its tick's time): every sample reports it as the
    # runtime's AppliedDuty does (host.runtime.input_gate): applied from then until it expired or up
    # to the sample, whichever is first (a lost exchange loses the command, so the robot held it)
    held = {r: ((0.0, 0.0), 0.0) for r in ids}
    # and the runtime's input gate: a robot whose exchange failed had an unknown input; after
    # REINIT_AFTER_GAP_TICKS of them its filters restart at its next measurement (host.runtime.mission)
    gate = InputGate(ids)
    seqs = dict.fromkeys(ids, 0)  # the COMMAND seq sent this tick (the tick number)
    bad = dict.fromkeys(ids, False)  # Gilbert-Elliott state
    dt = 0.01
    expiry_s = EXPIRY_TICKS * dt
    radius2 = (2 * cfg.safety.robot_radius) ** 2
    dmin2 = (cfg.safety.d_min - 0.005) ** 2
    touched: set[tuple[int, int]] = set()
    close: set[tuple[int, int]] = set()
    driven = modified = 0
    ticks = round(draw.duration_s / dt)
    onset = {r: min((f.onset_s for f in draw.faults if f.robot == r), default=math.inf) for r in ids}
    alarmed: set[int] = set()
    for k in range(ticks):
        t = (k + 1) * dt
        seqs = dict.fromkeys(ids, (k + 1) & 0xFFFF)
        lost = {}
        for i, r in enumerate(ids):
            good_loss, frac, mean_ms = draw.loss[i]
            if frac > 0:  # two-state chain with the burst fraction as its stationary bad share
                p_exit = dt * 1e3 / mean_ms
                p_enter = p_exit * frac / max(1e-9, 1.0 - frac)
                bad[r] = (rng.random() >= p_exit) if bad[r] else (rng.random() < p_enter)
            lost[r] = bad[r] or rng.random() < good_loss
        meas: dict[int, Measurement | None] = {}
        for r in ids:
            st = states[r]
            if lost[r]:
                meas[r] = None
                continue
            nz = rng.standard_normal(5)
            duty, since = held[r]
            gate.saw_telemetry(r, seqs[r], 0)  # this tick's exchange worked: it names this tick's command
            meas[r] = Measurement(st.x + sxy * nz[0], st.y + sxy * nz[1], st.phi + sphi * nz[2],
                                  st.omega_r + draw.wheel_noise * nz[3],
                                  st.omega_l + draw.wheel_noise * nz[4], t, applied_duty=duty,
                                  applied_span=(since, min(since + expiry_s, t)))
        meas = gate.apply(meas, seqs, ctl)
        t0 = time.perf_counter()
        cmds = ctl.tick(meas, dt)
        out.tick_ms.append((time.perf_counter() - t0) * 1e3)
        for row in np.flatnonzero(ctl.estimator.detected).tolist():
            r = ctl.robots[row]
            if t < onset[r]:  # the robot was healthy when its estimator detected a fault
                alarmed.add(r)
        if ctl.safety is not None:
            rec = ctl.safety.last
            modified += len(rec.modified)
            out.infeasible += len(rec.infeasible)
        for r in ids:
            st_a = ctl.agents[r].status
            if st_a is not None and st_a.reference is not None:
                driven += 1
            c = cmds[r]
            if not lost[r]:
                applied[r] = (c.duty_right / 255, c.duty_left / 255) if c.enable else (0.0, 0.0)
                held[r] = (applied[r], t)
                age[r] = 0
            else:
                age[r] += 1
                if age[r] >= EXPIRY_TICKS:
                    applied[r] = (0.0, 0.0)  # expired: the failsafe stops the motors
            dr, dl = sched.duties(r, t, *applied[r])
            th_r, th_l = sched.effectiveness(r, t)
            states[r] = step_robot(states[r], dr, dl, params, dt, th_r, th_l)
        xy = np.array([[states[r].x, states[r].y] for r in ids])
        d2 = ((xy[:, None, :] - xy[None, :, :]) ** 2).sum(axis=2)
        iu = np.triu_indices(draw.n, 1)
        pair_d2 = d2[iu]
        m = float(pair_d2.min())
        out.min_separation_m = min(out.min_separation_m, math.sqrt(m))
        for a in np.flatnonzero(pair_d2 < radius2).tolist():
            touched.add((int(iu[0][a]), int(iu[1][a])))
        for a in np.flatnonzero(pair_d2 < dmin2).tolist():
            close.add((int(iu[0][a]), int(iu[1][a])))
        if t >= 1.0:
            out.formation_sq += _formation_error(ctl, ids, states) ** 2
            out.formation_ticks += 1
    out.false_alarm_robots = sorted(alarmed)
    out.false_alarms = len(alarmed)
    out.collisions = len(touched)
    out.below_d_min = len(close)
    out.active_fraction = modified / driven if driven else 0.0


def _formation_error(ctl: Any, ids: list[int], states: dict[int, Any]) -> float:
    """max over member pairs of |(p_i − p_j) − (r_i − r_j)| with the TRUE positions."""
    pts = []
    for r in ids:
        st = ctl.agents[r].status
        if st is None or st.excluded or st.reference is None:
            continue
        s = states[r]
        pts.append((s.x - st.reference.x, s.y - st.reference.y))
    if len(pts) < 2:
        return 0.0
    a = np.array(pts)
    d = np.sqrt(((a[:, None, :] - a[None, :, :]) ** 2).sum(axis=2))
    return float(d.max())
