"""The team controller's per-tick entry point: measurements in, wheel commands out.

    ctl = TeamController([1, 2, 3, 4], TeamControllerConfig())
    commands = ctl.tick({1: Measurement(...), 2: None, ...}, dt=0.01)   # dict[id, WheelCommand]
    ctl.diagnostics[2]                                                   # RobotDiagnostics for logging

Per tick: (1) the healthy-motor twin integrates the previous commands over dt into η_in (a new
interval, named by this tick, ending at the controller's new time);
(2) every sample that arrived is put in the fusion buffer (host.estimation.fusion) at the interval
its sample time falls on (late, duplicated, out-of-order and too-old samples are sorted out there);
where a sample reports the duty the robot actually applied over its interval, that interval is
corrected (a lost or expired command must not look like a fault);
(3) the fault estimator steps all robots (batched; row i sees only robot i's data) at the fusion
horizon, ``fusion.horizon_ticks`` ticks behind now, with whatever the buffer holds for that
interval (a slot without samples is a gap), and the pose and wheel speeds are carried forward to
now (host.estimation.latency, the output predictor);
(4) each robot's agent runs on its own diagnosis and its bus inbox and publishes its message; the
agents of this process run batched (host.team.batch.AgentBatch; ``agents="batched"``) or as one
host.team.agent.RobotAgent each (``agents="per-agent"``, the reference the batch is tested against);
the default ``"auto"`` batches every team when the batch's compiled control law loads
(host.team.batch_kernel), else teams of ``BATCH_FROM`` robots or more; ``DAFTC_AGENTS=per-agent``
makes it run the reference, ``DAFTC_AGENTS=numpy`` the batch's numpy law (the same floats every way);
(5) their SMC duties become the COMMANDs in one place, :meth:`TeamController._motor_commands`;
(6) the bus delivers, so every agent sees the same messages next tick.
No clock is read: time is the sum of the dt arguments, and Measurement.stamp is on the same scale.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

# np.median imports numpy.ma on its first call, and its first call is the noise adapter's end of
# the start-up window, inside a tick: 0.1-0.2 s in that one tick (an overrun of the 10 ms deadline,
# measured with cProfile on bench/controller.py); imported here, with the controller
import numpy as np
import numpy.ma

from host.control.batch import quantise_duty
from host.control.dynamics import WheelDynamics
from host.control.formation import robot_reference
from host.control.motor_model import DUTY_STEPS, HealthyMotorTwin, PerWheelMotorTwin, WheelParams
from host.control.safety_filter import SafetyFilter
from host.errors import ControlError, TeamError
from host.estimation.estimator import (
    LEFT_WHEEL,
    RIGHT_WHEEL,
    Diagnosis,
    FaultEstimator,
    input_variance,
)
from host.estimation.fusion import SampleBuffer
from host.estimation.latency import DelayedInputs, predict_pose
from host.estimation.link import LinkMonitor
from host.team import batch_kernel
from host.team.agent import AgentStatus, RobotAgent, WheelCommand
from host.team.batch import AgentBatch, BatchAgent
from host.team.bus import Bus, InProcessBus, TeamBus
from host.team.config import TeamControllerConfig
from host.team.graph import TeamGraph
from host.team.rebase import nearest_path_parameter
from host.team.safety_hook import safety_duties

#: fused intervals the healthy-motor twin keeps so a late applied-duty report can still correct
#: them (a burst of lost exchanges: the robot held its last command, or stopped at its expiry)
REPORT_HISTORY_TICKS = 12
_WHEELS = np.array([RIGHT_WHEEL, LEFT_WHEEL])  # (2,) the isolation that scales column 0, 1 of (B, 2)
GLUE_KINDS = ("fast", "plain")  # TeamController(glue=...): how the tick's per-robot input/output is handled
ROWS_IN_PYTHON = 16  # glue "fast": per-row steps up to this many robots run as Python floats
GLUE_ENV = "DAFTC_GLUE"  # "plain": the default glue="fast" runs the plain reference instead
AGENT_KINDS = ("auto", "batched", "per-agent")  # TeamController(agents=...): host.team.batch, host.team.agent
BATCH_FROM = 8  # agents="auto" without the compiled law (host.team.batch_kernel: then every team is
# batched) batches teams of at least this many robots: below, the batch's fixed numpy
# cost per tick is more than the per-agent Python it saves (bench/controller.py --agents: 4 robots
# 1.29 vs 0.96 ms, 8 robots 1.31 vs 1.54 ms, tick minus estimator, CPU time, loaded VM); both give the
# same floats (tests/controller/test_batch_equivalence.py)


@dataclass(frozen=True)
class Measurement:
    """One robot's samples that arrived in one tick, as the estimator uses them.

    Two parts with their own sample times: the pose (x, y, phi; from POSE, or dead-reckoned in the
    pose-only configuration; NaN when there is none) taken at ``pose_stamp`` (None: at ``stamp``),
    and the TELEMETRY part (encoder wheel speeds, gyro yaw rate, battery, applied duty; the speeds
    NaN and gyro None when no TELEMETRY came) taken at ``stamp``.  ``stamp_uncertainty`` bounds the
    mapping of the robot's clock onto host time: the sample was taken in [stamp, stamp + it].
    """

    x: float  # m
    y: float  # m
    phi: float  # rad
    omega_r: float  # rad/s
    omega_l: float  # rad/s
    stamp: float  # s, when the sample was taken, on the controller's time scale (sum of dt)
    battery_voltage: float | None = None  # V, from TELEMETRY.battery; the twin and the inverse motor
    # model scale their drive with it (None: keep the last value, initially motor.v_supply)
    applied_duty: tuple[float, float] | None = None  # (right, left) duty fractions the robot actually
    # applied over the interval ending at this sample (from TELEMETRY.last_command_seq and its failsafe
    # flag: (0, 0) when its motors were off); None: assume the last command was applied (after a robot's
    # samples carried reports: it is unknown, the estimator widens the twin's rows, docs/estimator.md)
    gyro_z: float | None = None  # rad/s, the gyro's yaw rate at stamp (None: not measured)
    pose_stamp: float | None = None  # s, when the pose was measured (None: at stamp)
    stamp_uncertainty: float = 0.0  # s, width of the bound on stamp (the clock mapping's uncertainty)
    pose_dead_reckoned: bool = False  # the pose is the host's dead reckoning from the encoders: fused
    # only when the encoders are not (the pose-only configuration), else they would count twice
    applied_span: tuple[float, float] | None = None  # s, controller times (since, until): the robot applied
    # applied_duty from since to until, then nothing (its command expired) up to this sample; None: since
    # its previous report, up to this sample


@dataclass(slots=True)
class RobotDiagnostics:
    diagnosis: Diagnosis
    status: AgentStatus | None
    eta_in: tuple[float, float]  # healthy-motor wheel speeds over the last tick (EKF input)


class TeamController:
    def __init__(self, robots: Sequence[int], cfg: TeamControllerConfig | None = None,
                 bus: Bus | None = None, agents: str = "auto",
                 wheel_params: Mapping[int, WheelParams] | None = None,
                 team: Sequence[int] | None = None, glue: str = "fast") -> None:
        if len(set(robots)) != len(robots) or not robots:
            raise TeamError(f"robot ids must be distinct and non-empty, got {list(robots)}")
        if agents not in AGENT_KINDS:
            raise TeamError(f"agents must be one of {', '.join(AGENT_KINDS)}, got {agents!r}")
        if glue not in GLUE_KINDS:
            raise TeamError(f"glue must be one of {', '.join(GLUE_KINDS)}, got {glue!r}")
        # the tick's per-robot glue (samples into the fusion buffer, link checks, diagnostics,
        # COMMANDs): "fast" one call per tick over the rows, "plain" the reference, one call per robot
        # and sensor group (the same results, tests/controller/test_tick_glue.py)
        self.glue = "plain" if os.environ.get(GLUE_ENV, "").lower() == "plain" else glue
        self.cfg = cfg = cfg or TeamControllerConfig()
        self.robots = list(robots)
        self.index = {r: k for k, r in enumerate(self.robots)}
        n = len(self.robots)
        self.n = n
        # the whole team (default: robots); robots are the agents of this process (host.agent: a team
        # split across processes), the others' messages come over the bus
        self.team = list(team) if team is not None else self.robots
        if not set(self.robots) <= set(self.team):
            raise TeamError(f"robots {self.robots} must be members of the team {self.team}")
        self.bus = bus if bus is not None else InProcessBus(self.team)
        if isinstance(self.bus, TeamBus) and not self.bus.has_clock:  # messages carry their sample time
            self.bus.bind_clock(lambda: self.t)
        self.path = cfg.trajectory.build()
        self.graph = TeamGraph(self.team, cfg.graph)
        dyn = WheelDynamics.from_config(cfg.robot)
        # a calibration (host.calibrate): the twin takes each robot's own wheels; none: the nominal twin
        self.twin = (HealthyMotorTwin(n, cfg.robot.motor, dyn) if not wheel_params else
                     PerWheelMotorTwin(n, cfg.robot.motor, dyn, [wheel_params.get(r) for r in self.robots]))
        fusion = cfg.estimator.fusion
        self.horizon = max(fusion.horizon_ticks, cfg.estimator.link.latency_ticks)
        self.inputs = DelayedInputs(self.twin, n, self.horizon, REPORT_HISTORY_TICKS)
        self.buffer = SampleBuffer(n, fusion.max_clock_uncertainty_s)
        self._pose_delay = fusion.pose_delay_s
        self._fuses_encoders = cfg.estimator.ekf.measure_wheel_speeds
        ekf = cfg.estimator.ekf  # the twin's timing (s) and gain uncertainty, (wheels, gyro); None if all 0
        timing = np.array([ekf.wheel_timing_s, ekf.gyro_timing_s])
        gain = np.array([ekf.wheel_model_error, ekf.gyro_model_error])
        self._timing = (timing, gain) if timing.any() or gain.any() else None
        self._rho = cfg.robot.r / (2.0 * cfg.robot.L)
        self._zeros = np.zeros((n, 2))
        self._ones = np.ones((n, 2))  # copied where a (B, 2) of ones is needed (np.ones costs 5x a copy)
        self.supply = np.full(n, cfg.robot.motor.v_supply)  # (B,) low-passed battery voltages, V
        self._supply_seen = np.zeros(n, dtype=bool)  # (B,) the first report sets the filter, later ones
        # low-pass
        self.estimator = FaultEstimator(n, cfg.estimator, cfg.robot.r, cfg.robot.L)
        self.link = LinkMonitor(n, cfg.estimator.link)
        self.batch: AgentBatch | None = None
        self.agents: dict[int, RobotAgent] | dict[int, BatchAgent]
        if agents == "auto":  # batched at any size when the compiled law loads (the same floats)
            agents = ("per-agent" if batch_kernel.per_agent_forced() else
                      "batched" if n >= BATCH_FROM or batch_kernel.load() is not None else "per-agent")
        self.agents_kind = agents
        if agents == "batched":
            self.batch = AgentBatch(self.robots, self.team, cfg, self.bus, self.path, self.graph,
                                    wheel_params=wheel_params)
            self.agents = self.batch.agents
        else:
            self.agents = {r: RobotAgent(r, self.team, cfg, self.bus, self.path, self.graph,
                                         (wheel_params or {}).get(r))
                           for r in self.robots}
        self._agent_rows = [self.agents[r] for r in self.robots]  # the agents in row order
        for k, r in enumerate(self.robots):  # where a robot starts if no pose ever comes
            ref = robot_reference(self.path, 0.0, 1.0, self.agents[r].offset())
            self.estimator.initial_pose[k] = (ref.x, ref.y, ref.phi)
        self.duty = np.zeros((n, 2))  # (B, 2) last commanded duties as fractions, (right, left)
        self.poses_now = np.zeros((n, 3))  # (B, 3) the pose estimates (x, y, φ) the agents used this tick
        self.t = 0.0
        self.tick_no = 0
        self.diagnostics: dict[int, RobotDiagnostics] = {}
        self._dim_y = self.estimator.dim_y
        self._newest_wheels: list[tuple[int, float, float] | None] = [None] * n  # (slot, ω_R, ω_L)
        # per row: a sample with an applied-duty report came (the runtime reports); a later sample
        # without one is then an unknown input (an ambiguous gap), not "no reports here"
        self._reports_seen = [False] * n
        cal = [wheel_params.get(r) for r in self.robots] if wheel_params else None
        self.safety = (SafetyFilter(n, cfg.safety, cfg.robot, cfg.tracker, cfg.smc, wheels=cal)
                       if cfg.safety.enabled else None)  # docs/safety.md; None: the SMC's duties go out

    def readmit(self, robot: int) -> None:
        """Clear robot's latched exclusion and restart its estimator (an operator's decision)."""
        self.agents[robot].readmit()
        self.estimator.reset_robot(self.index[robot])

    def restart_filters(self, robot: int) -> None:
        """Restart ``robot``'s three filters at its next measurement (probabilities kept).  The
        runtime's input gate calls this after a long gap with unknown input; the run log records
        it so ``daftc replay`` does the same.  The healthy-motor twin keeps its own prediction:
        restarting it at the measured wheel speeds as well raised the peak P(fault) of a healthy
        robot on the lossy_link scenario from 0.257 to 0.316 (60 s, seed of the scenario).  What it
        does not know is which of the window's duties the robot applied during the gap: the spread of
        their steady-state speeds bounds the twin's wheel-speed error, which decays with the motor's
        slower mode (docs/estimator.md, "Unknown input")."""
        k = self.index[robot]
        self.estimator.restart(k, *self._input_spread(k))

    def _input_spread(self, k: int) -> tuple[tuple[float, float], float]:
        """How far row k's twin may be from its robot when which of the window's commands it applied is
        unknown: half the spread of their steady-state speeds per wheel (rad/s), and the time constant
        (s) that error decays with (docs/estimator.md, "Unknown input after a gap")."""
        duties = np.array([iv.duty[k] for iv in self.inputs.window])  # (N, 2) the candidates
        motor = self.twin.motor
        spread = (duties.max(axis=0) - duties.min(axis=0)) * motor.drive_gain / motor.damping
        return (0.5 * float(spread[0]), 0.5 * float(spread[1])), max(self.twin.tau_sum, self.twin.tau_diff)

    # -- the runtime's link decisions (host.runtime.link_policy, host.runtime.reachability) ----------

    def set_unreachable(self, robot: int, unreachable: bool) -> None:
        """The runtime cannot reach ``robot`` (True) or can again (False): it leaves or rejoins the
        formation, its neighbours re-form (not a fault: no exclusion, nothing latched)."""
        self.agents[robot].set_unreachable(unreachable)

    def set_hold(self, hold: bool) -> None:
        """Hold the whole team (the gateway link is lost): path clocks stop, duties 0."""
        for agent in self._agent_rows:
            agent.set_hold(hold)

    @property
    def path_s(self) -> float:
        """The team's path parameter (every agent's clock holds the same value)."""
        return self._agent_rows[0].clock.s

    def nearest_path_parameter(self) -> float:
        """The path parameter nearest the members' estimated positions (host.team.rebase)."""
        poses: dict[int, tuple[float, float]] = {}
        offsets: dict[int, tuple[float, float]] = {}
        for r, agent in self.agents.items():
            d = self.diagnostics.get(r)
            if d is None or agent.excluded or agent.unreachable or not d.diagnosis.initialised:
                continue
            poses[r] = (float(d.diagnosis.pose[0]), float(d.diagnosis.pose[1]))
            offsets[r] = agent.offset()
        return nearest_path_parameter(self.path, self.path_s, poses, offsets)

    def rebase(self, s: float) -> None:
        """Move every agent's path clock to ``s`` (before releasing a hold: no catch-up)."""
        for agent in self._agent_rows:
            agent.rebase(s)


    def _slot(self, stamp: float, ends: list[tuple[int, float]], dt: float,
              slots: dict[float, tuple[int, float]]) -> tuple[int, float]:
        """(slot, its end time) of a sample taken at stamp (SampleBuffer.slot_of and _slot_end);
        slots memoises them for this tick (slot_of is pure, and a team's samples share stamps)."""
        got = slots.get(stamp)
        if got is None:
            slot = self.buffer.slot_of(stamp, ends, self.t, dt)
            got = slots[stamp] = (slot, _slot_end(ends, slot))  # type: ignore[arg-type]
        return got

    def _buffer(self, k: int, m: Measurement, ends: list[tuple[int, float]], dt: float,
                slots: dict[float, tuple[int, float]] | None = None) -> None:
        """Put robot row k's samples in the fusion buffer at their slots; apply a reported duty.
        slots: :meth:`_slot`'s memo for this tick (None: a fresh one)."""
        slots = {} if slots is None else slots
        buf = self.buffer
        wheel_slot: int | None = None
        end = math.nan
        if math.isfinite(m.omega_r) and math.isfinite(m.omega_l):  # a TELEMETRY part
            slot, end = self._slot(m.stamp, ends, dt, slots)
            wheel_slot = slot
            u = m.stamp_uncertainty
            if buf.add(k, "wheels", (m.omega_r, m.omega_l), m.stamp, slot, end, u):
                prev = self._newest_wheels[k]
                if prev is None or slot >= prev[0]:
                    self._newest_wheels[k] = (slot, m.omega_r, m.omega_l)
            if m.gyro_z is not None:
                buf.add(k, "gyro", (m.gyro_z,), m.stamp, slot, end, u)
            if m.applied_duty is not None:
                self._reports_seen[k] = True
                if u <= buf.max_uncertainty:  # even when too old to fuse
                    self.inputs.report(k, m.applied_duty, m.stamp, m.applied_span)
            elif self._reports_seen[k]:  # its samples carry reports, this one cannot: which commands
                self.estimator.widen_input(k, *self._input_spread(k))  # it applied is unknown
        if (math.isfinite(m.x) and math.isfinite(m.y) and math.isfinite(m.phi)
                and not (m.pose_dead_reckoned and self._fuses_encoders)):
            ps = m.stamp if m.pose_stamp is None else m.pose_stamp
            ps -= self._pose_delay
            if ps != m.stamp or wheel_slot is None:  # else the TELEMETRY part's slot (slot_of is pure)
                wheel_slot, end = self._slot(ps, ends, dt, slots)
            buf.add(k, "pose", (m.x, m.y, m.phi), ps, wheel_slot, end)

    def _battery(self, arrived: Sequence[Sequence[Measurement]], alpha: float) -> None:
        """Each row's newest battery voltage, where a valid one came, into ``self.supply`` (B,): the
        first sets the filter, later ones low-pass with alpha (the plain reference, row by row)."""
        volts = [(k, a[-1].battery_voltage) for k, a in enumerate(arrived) if a]
        volts = [(k, v) for k, v in volts if v is not None and v > 0]
        if volts:
            seen = self._supply_seen
            later = [(k, v) for k, v in volts if seen[k]]
            if later:
                rows, v_new = np.array([k for k, _ in later]), np.array([v for _, v in later], dtype=float)
                self.supply[rows] = self.supply[rows] + alpha * (v_new - self.supply[rows])
            for k, v in volts:
                if not seen[k]:
                    self.supply[k] = v
                    seen[k] = True

    def _battery_rows(self, arrived: Sequence[Sequence[Measurement]], alpha: float) -> None:
        """:meth:`_battery` in one pass over the rows as Python floats (glue "fast"): the same IEEE
        operations per row (s + alpha (v - s), or v for a row's first), so the same values; the
        arrays are read and written once, and only on a tick where a valid voltage came."""
        vals: list[float] | None = None
        seen: list[bool] = []
        for k, a in enumerate(arrived):
            if a:
                v = a[-1].battery_voltage
                if v is not None and v > 0:
                    if vals is None:
                        vals, seen = self.supply.tolist(), self._supply_seen.tolist()
                    if seen[k]:
                        s = vals[k]
                        vals[k] = s + alpha * (float(v) - s)
                    else:
                        vals[k] = float(v)
                        seen[k] = True
        if vals is not None:
            self.supply[:] = vals
            self._supply_seen[:] = seen

    def _buffer_rows(self, arrived: Sequence[Sequence[Measurement]], ends: list[tuple[int, float]],
                     dt: float, slots: dict[float, tuple[int, float]]) -> None:
        """:meth:`_buffer` for every row's samples of this tick in one call (glue "fast"): the same
        calls on the buffer, the twin's reports and the estimator, in the same order, with each
        sample's groups stored by one SampleBuffer.add_sample."""
        buf = self.buffer
        add_sample = buf.add_sample
        max_u = buf.max_uncertainty
        slot_of = self._slot
        memo = slots.get  # _slot's memo read inline first (a team's samples share their stamps)
        report = self.inputs.report
        newest = self._newest_wheels
        seen = self._reports_seen
        pose_delay = self._pose_delay
        fuses = self._fuses_encoders
        isfinite = math.isfinite
        nan = math.nan
        for k, batch in enumerate(arrived):
            for m in batch:
                stamp = m.stamp
                wr, wl = m.omega_r, m.omega_l
                tel = isfinite(wr) and isfinite(wl)
                slot, end = (memo(stamp) or slot_of(stamp, ends, dt, slots)) if tel else (-1, nan)
                x, y, phi = m.x, m.y, m.phi
                pose = (isfinite(x) and isfinite(y) and isfinite(phi)
                        and not (m.pose_dead_reckoned and fuses))
                pslot, pend, ps = slot, end, stamp
                if pose:
                    ps = stamp if m.pose_stamp is None else m.pose_stamp
                    ps -= pose_delay
                    if ps != stamp or not tel:
                        pslot, pend = memo(ps) or slot_of(ps, ends, dt, slots)
                u = m.stamp_uncertainty
                if add_sample(k, stamp, slot, end, u, wr, wl, m.gyro_z, ps, pslot, pend, x, y, phi, tel,
                              pose):
                    prev = newest[k]
                    if prev is None or slot >= prev[0]:
                        newest[k] = (slot, wr, wl)
                if tel:
                    if m.applied_duty is not None:
                        seen[k] = True
                        if u <= max_u:  # even when too old to fuse
                            report(k, m.applied_duty, stamp, m.applied_span)
                    elif seen[k]:  # its samples carry reports, this one cannot (see _buffer)
                        self.estimator.widen_input(k, *self._input_spread(k))

    def safety_record(self) -> dict[str, Any] | None:
        """The safety filter's last step as the run log's /safety topic holds it (None: filter off):
        {"modified": robots whose duties it changed, "infeasible": robots it stopped, "constraints":
        rows handed to QPs, "min_distance_m": smallest centre distance of the estimates, "min_pair",
        "d_min_m"}."""
        return None if self.safety is None else self.safety.record(self.robots)

    def consistency(self) -> dict[str, Any]:
        """The latest estimator step's consistency record of the robots that had an update, as the
        run log's /consistency topic holds it: {"<id>": {"nis": [n0, nR, nL], "innovation": 3 lists of 6
        (null where not measured: JSON has no NaN, so Foxglove and any JSON reader decode it), "dof":
        measured components, "r": the 6 R variances used}}."""
        est = self.estimator
        rows = est.dof.nonzero()[0]
        if not len(rows):
            return {}
        nis, inn, r_used = est.nis.tolist(), est.innovation.tolist(), est.r_used.tolist()
        return {str(self.robots[k]): {"nis": _json_numbers(nis[k]),
                                      "innovation": [_json_numbers(row) for row in inn[k]],
                                      "dof": int(est.dof[k]), "r": _json_numbers(r_used[k])}
                for k in rows.tolist()}

    def tick(self, measurements: Mapping[int, Measurement | Sequence[Measurement] | None], dt: float
             ) -> dict[int, WheelCommand]:
        """One tick; measurements holds per robot what arrived since the last tick: None, one
        Measurement, or several (oldest first; e.g. two TELEMETRY bunched by arrival jitter)."""
        if not self.index.keys() >= measurements.keys():
            unknown = next(r for r in measurements if r not in self.index)
            raise TeamError(f"measurement for unknown robot {unknown!r}")
        self.tick_no += 1
        self.t += dt
        inputs = self.inputs
        alpha = min(dt / self.cfg.robot.motor.battery_filter_time, 1.0)
        get = measurements.get
        arrived: list[Sequence[Measurement]] = [  # (B,) each row's samples, oldest first
            () if got is None else (got,) if isinstance(got, Measurement) else got
            for got in (get(r) for r in self.robots)]
        # each row's newest battery voltage, where one came: the first sets the filter, later ones low-pass
        if self.glue == "fast":
            self._battery_rows(arrived, alpha)
        else:
            self._battery(arrived, alpha)
        inputs.push(self.duty, dt, self.supply, self.tick_no, self.t)
        ends = [(iv.tick, iv.t_end) for iv in inputs.fusion_window()]  # (tick, end time), the horizon first
        slots: dict[float, tuple[int, float]] = {}  # stamp -> (slot, end): the team's samples share stamps
        if self.glue == "fast":
            self._buffer_rows(arrived, ends, dt, slots)
        else:
            for k, batch in enumerate(arrived):
                for m in batch:
                    self._buffer(k, m, ends, dt, slots)
        inputs.apply_reports()  # what the robots report they applied beats what we sent
        sampled, newer = inputs.sampled(), inputs.newer()
        est = self.estimator
        ekf = self.cfg.estimator.ekf
        if sampled is not None:  # the window is full: the banks step at the horizon
            t_end, s_tick = sampled.t_end, sampled.tick
            if self.glue == "fast":  # which rows had samples, from the buffer (the same flags)
                y, flag_list = self.buffer.take_flags(s_tick)
                flags = np.array(flag_list, dtype=bool)
                self.link.accept_rows(flag_list, t_end, t_end, s_tick)
            else:
                y = self.buffer.take(s_tick)
                flags = np.isfinite(y).any(axis=1)
                accept = self.link.accept
                for k, flag in enumerate(flags.tolist()):
                    accept(k, t_end if flag else None, t_end, s_tick)
            u_mean, u_end, dt_s = sampled.mean, sampled.end, sampled.dt
            d_mean, d_end = sampled.drive_mean, sampled.drive_end
            u_wheel, d_wheel = (u_mean, d_mean) if ekf.wheel_speed_average else (u_end, d_end)
            r_input = None if self._timing is None else input_variance(
                sampled.omega0, sampled.end, dt_s, self._timing[0], self._timing[1], self._rho,
                est.bank.states()[:, :, 3], sampled.drive0, sampled.drive_end)  # (B, 3, 6) per filter
            est.step(y, flags, u_mean, u_wheel, dt_s, d_mean, d_wheel, u_end, d_end, r_input)
        else:
            u_mean = self._zeros
        # θ̂ of the isolated wheel scales the model's wheel speeds (1 elsewhere), shape (B, 2)
        theta = est.bank.states()[:, 1:, 3]  # (B, 2) θ_R of the right filter, θ_L of the left one
        if self.glue == "fast" and not np.count_nonzero(est.isolated):  # no wheel isolated (NO_FAULT
            scale = self._ones.copy()  # is 0): all 1, what np.where gives when no row matches
        else:
            scale = np.where(est.isolated[:, None] == _WHEELS, theta, 1.0)
        diags = est.diagnoses()
        if newer and sampled is not None:  # carry the estimate from the horizon to now
            poses = predict_pose(est.pose, scale, newer, self.cfg.robot.r, self.cfg.robot.L)  # (B, 3)
        else:  # the diagnoses' poses are current
            poses = np.array([d.pose_tuple for d in diags]).reshape(self.n, 3)
        loss = scale - 1.0
        model_now = inputs.now + loss * inputs.now_drive  # (B, 2)
        eta_out = (self._eta_out_rows if self.glue == "fast" and self.n <= ROWS_IN_PYTHON else
                   self._eta_out)(model_now, loss, ekf.wheel_speed_average)  # (B, 2)
        held = self._smc_integrals() if self.safety is not None else None  # before this tick's SMC step
        if self.batch is not None:
            duty, enable = self.batch.control(diags, eta_out, dt, poses, self.supply, scale)
        else:
            supply, pose_list, eta_list = self.supply.tolist(), poses.tolist(), eta_out.tolist()
            out = [agent.control(diags[k], (eta_list[k][0], eta_list[k][1]), dt, pose_list[k], supply[k])
                   for k, agent in enumerate(self._agent_rows)]
            duty = np.array([(d0, d1) for d0, d1, _ in out]).reshape(self.n, 2)
            enable = [en for _, _, en in out]
        self.poses_now = poses  # (B, 3) the poses the agents used
        statuses = self.batch.status if self.batch is not None else [a.status for a in self._agent_rows]
        if self.safety is not None:  # between the SMC and the COMMANDs (docs/safety.md)
            duty = safety_duties(self, duty, enable, eta_out, scale, statuses, dt, diags)
            if held is not None and self.safety.last.modified and self.cfg.smc.anti_windup:
                self._hold_smc_integrals(held, self.safety.last.modified)
        commands = self._motor_commands(duty, enable)
        if self.glue == "fast":  # the same records, built by map over the rows
            self.diagnostics.update(zip(self.robots, map(RobotDiagnostics, diags, statuses,
                                                         map(tuple, u_mean.tolist())), strict=True))
        else:
            u_mean_list = u_mean.tolist()
            for k, r in enumerate(self.robots):
                um = u_mean_list[k]
                self.diagnostics[r] = RobotDiagnostics(diags[k], statuses[k], (um[0], um[1]))
        self.bus.deliver()
        return commands

    def _smc_integrals(self) -> tuple[np.ndarray, np.ndarray]:
        """Every row's SMC integrals (∫e, ∫γ), each (B, 2), copied (taken before the SMC steps)."""
        if self.batch is not None:
            return self.batch.smc.int_e.copy(), self.batch.smc.int_g.copy()
        rows = self._agent_rows
        return (np.array([a.smc.int_e for a in rows], dtype=float).reshape(self.n, 2),  # type: ignore[union-attr]
                np.array([a.smc.int_g for a in rows], dtype=float).reshape(self.n, 2))  # type: ignore[union-attr]

    def _hold_smc_integrals(self, held: tuple[np.ndarray, np.ndarray], rows: Sequence[int]) -> None:
        """Undo this tick's SMC integration on the rows the safety filter changed, as for a
        saturated wheel (docs/model.md §7, docs/safety.md): integrating an error the filter causes
        would wind up."""
        ie, ig = held
        if self.batch is not None:
            idx = np.asarray(list(rows), dtype=int)
            self.batch.smc.int_e[idx] = ie[idx]
            self.batch.smc.int_g[idx] = ig[idx]
            return
        for k in rows:
            smc = self._agent_rows[k].smc  # type: ignore[union-attr]
            smc.int_e, smc.int_g = ie[k].tolist(), ig[k].tolist()

    def _eta_out(self, model_now: np.ndarray, loss: np.ndarray, average: bool) -> np.ndarray:
        """Each row's wheel speeds now, (B, 2): its newest measured speeds carried forward by the
        θ̂-scaled model (measured + model now − model at the measurement's interval) where that
        interval is still in the window, else the model's own (the healthy response scaled by θ̂ of
        the isolated wheel).  model_now (B, 2), loss = θ̂ scale − 1 (B, 2)."""
        eta = model_now.copy()
        newest = self._newest_wheels
        if not any(newest):
            return eta
        slots = np.array([-3 if w is None else w[0] for w in newest])  # (B,) -3: none
        measured = np.array([(0.0, 0.0) if w is None else (w[1], w[2]) for w in newest])  # (B, 2)
        for iv in self.inputs.fusion_window():  # the sampled interval and newer
            rows = slots == iv.tick
            if rows.any():
                model = (iv.mean + loss * iv.drive_mean) if average else (iv.end + loss * iv.drive_end)
                eta[rows] = measured[rows] + model_now[rows] - model[rows]
        return eta

    def _eta_out_rows(self, model_now: np.ndarray, loss: np.ndarray, average: bool) -> np.ndarray:
        """:meth:`_eta_out` row by row in Python floats (glue "fast", teams up to ``ROWS_IN_PYTHON``
        robots: below that, a dozen numpy calls on (B, 2) arrays cost more than the loop): the same
        operations on the same floats per row (measured + model now − (mean + loss · drive)), so
        the same values."""
        newest = self._newest_wheels
        if not any(newest):
            return model_now.copy()
        by_tick = {iv.tick: iv for iv in self.inputs.fusion_window()}  # the sampled interval and newer
        rows: list[list[float]] | None = None  # model_now as lists, rows replaced where measured
        lists: dict[int, tuple[list[list[float]], list[list[float]]]] = {}
        for k, w in enumerate(newest):
            if w is None:
                continue
            iv = by_tick.get(w[0])
            if iv is None:
                continue
            if rows is None:
                rows, loss_l = model_now.tolist(), loss.tolist()
            got = lists.get(w[0])
            if got is None:
                got = lists[w[0]] = ((iv.mean.tolist(), iv.drive_mean.tolist()) if average else
                                     (iv.end.tolist(), iv.drive_end.tolist()))
            base, drive = got[0][k], got[1][k]
            lk, nk = loss_l[k], rows[k]
            rows[k] = [w[1] + nk[0] - (base[0] + lk[0] * drive[0]),
                       w[2] + nk[1] - (base[1] + lk[1] * drive[1])]
        return model_now.copy() if rows is None else np.array(rows, dtype=float).reshape(self.n, 2)

    def _motor_commands(self, duty: np.ndarray, enable: Sequence[bool]) -> dict[int, WheelCommand]:
        """The one place where the SMC's duties become the motor commands, for the batched and the
        per-agent agents alike.  duty (B, 2): the SMC's duty fractions in [−1, 1], (right, left), rows in
        ``self.robots`` order; enable (B,): the COMMAND's enable flag (False: motors off, duty 0).
        Quantises them to COMMAND integers, tells the agents what was sent (the duty rate limit of
        the next tick starts from it) and keeps the sent duties for the healthy-motor twin."""
        if np.count_nonzero(np.isfinite(duty)) != duty.size:
            bad = self.robots[int(np.nonzero(~np.isfinite(duty).all(axis=1))[0][0])]
            raise ControlError(f"robot {bad}: the SMC gave a non-finite duty {duty.tolist()!r}; "
                               "nothing is sent")
        q = quantise_duty(duty)  # (B, 2) integers in −255..255
        if self.glue == "fast" and self.batch is not None and all(enable):  # the usual tick: the same
            # values as below (np.where on an all-True mask is the array), built without the masks
            self.batch.last_duty = q
            q_list = q.tolist()
            self.duty = q / DUTY_STEPS
            return {r: WheelCommand(a, b, True) for r, (a, b) in zip(self.robots, q_list, strict=True)}
        on = np.asarray(enable, dtype=bool)
        if self.batch is not None:
            self.batch.commanded(q, enable)
        commands: dict[int, WheelCommand]
        if self.glue == "fast" and self.batch is not None:  # the same commands, built by map
            commands = dict(zip(self.robots, map(WheelCommand, q[:, 0].tolist(), q[:, 1].tolist(),
                                                 on.tolist()), strict=True))
        else:
            q_list = q.tolist()
            commands = {}
            for k, r in enumerate(self.robots):
                cmd = commands[r] = WheelCommand(q_list[k][0], q_list[k][1], bool(on[k]))
                if self.batch is None:
                    self._agent_rows[k].commanded(cmd)  # type: ignore[union-attr]
        self.duty = np.where(on[:, None], q / DUTY_STEPS, 0.0)
        return commands


def _json_numbers(values: list[float]) -> list[float | None]:
    """values with NaN (not measured) as None, which the run log writes as JSON null."""
    return [None if v != v else v for v in values]


def _slot_end(ends: list[tuple[int, float]], slot: int) -> float:
    """The end time of slot's interval (NaN for the out-of-window answers -1, -2)."""
    for tick, t_end in ends:
        if tick == slot:
            return t_end
    return math.nan
