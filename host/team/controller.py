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
(4) each robot's agent runs on its own diagnosis and its bus inbox and publishes its message;
(5) the bus delivers, so every agent sees the same messages next tick.
No clock is read: time is the sum of the dt arguments, and Measurement.stamp is on the same scale.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from host.control.dynamics import WheelDynamics
from host.control.formation import robot_reference
from host.control.motor_model import DUTY_STEPS, HealthyMotorTwin
from host.errors import TeamError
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
from host.team.agent import AgentStatus, RobotAgent, WheelCommand
from host.team.bus import Bus, InProcessBus
from host.team.config import TeamControllerConfig
from host.team.graph import TeamGraph
from host.team.rebase import nearest_path_parameter

#: fused intervals the healthy-motor twin keeps so a late applied-duty report can still correct
#: them (a burst of lost exchanges: the robot held its last command, or stopped at its expiry)
REPORT_HISTORY_TICKS = 12
_WHEELS = np.array([RIGHT_WHEEL, LEFT_WHEEL])  # (2,) the isolation that scales column 0, 1 of (B, 2)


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
    # flag: (0, 0) when its motors were off); None: assume the last command was applied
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
                 bus: Bus | None = None) -> None:
        if len(set(robots)) != len(robots) or not robots:
            raise TeamError(f"robot ids must be distinct and non-empty, got {list(robots)}")
        self.cfg = cfg = cfg or TeamControllerConfig()
        self.robots = list(robots)
        self.index = {r: k for k, r in enumerate(self.robots)}
        n = len(self.robots)
        self.n = n
        self.bus = bus if bus is not None else InProcessBus(self.robots)
        self.path = cfg.trajectory.build()
        self.graph = TeamGraph(self.robots, cfg.graph)
        dyn = WheelDynamics.from_config(cfg.robot)
        self.twin = HealthyMotorTwin(n, cfg.robot.motor, dyn)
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
        self.supply = np.full(n, cfg.robot.motor.v_supply)  # (B,) low-passed battery voltages, V
        self._supply_seen = [False] * n  # the first report sets the filter, later ones low-pass
        self.estimator = FaultEstimator(n, cfg.estimator, cfg.robot.r, cfg.robot.L)
        self.link = LinkMonitor(n, cfg.estimator.link)
        self.agents = {r: RobotAgent(r, self.robots, cfg, self.bus, self.path, self.graph)
                       for r in self.robots}
        self._agent_rows = [self.agents[r] for r in self.robots]  # the agents in row order
        for k, r in enumerate(self.robots):  # where a robot starts if no pose ever comes
            ref = robot_reference(self.path, 0.0, 1.0, self.agents[r].offset())
            self.estimator.initial_pose[k] = (ref.x, ref.y, ref.phi)
        self.duty = np.zeros((n, 2))  # (B, 2) last commanded duties as fractions, (right, left)
        self.t = 0.0
        self.tick_no = 0
        self.diagnostics: dict[int, RobotDiagnostics] = {}
        self._dim_y = self.estimator.dim_y
        self._newest_wheels: list[tuple[int, float, float] | None] = [None] * n  # (slot, ω_R, ω_L)

    def readmit(self, robot: int) -> None:
        """Clear robot's latched exclusion and restart its estimator (an operator's decision)."""
        self.agents[robot].readmit()
        self.estimator.reset_robot(self.index[robot])

    def restart_filters(self, robot: int) -> None:
        """Restart ``robot``'s three filters at its next measurement (probabilities kept).  The
        runtime's input gate calls this after a long gap with unknown input; the run log records
        it so ``daftc replay`` does the same.  The healthy-motor twin keeps its own prediction:
        restarting it at the measured wheel speeds as well raised the peak P(fault) of a healthy
        robot on the lossy_link scenario from 0.257 to 0.316 (60 s, seed of the scenario)."""
        self.estimator.restart(self.index[robot])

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


    def _buffer(self, k: int, m: Measurement, ends: list[tuple[int, float]], dt: float) -> None:
        """Put robot row k's samples in the fusion buffer at their slots; apply a reported duty."""
        now = self.t
        buf = self.buffer
        if math.isfinite(m.omega_r) and math.isfinite(m.omega_l):  # a TELEMETRY part
            slot = buf.slot_of(m.stamp, ends, now, dt)
            end = _slot_end(ends, slot)
            u = m.stamp_uncertainty
            if buf.add(k, "wheels", (m.omega_r, m.omega_l), m.stamp, slot, end, u):
                prev = self._newest_wheels[k]
                if prev is None or slot >= prev[0]:
                    self._newest_wheels[k] = (slot, m.omega_r, m.omega_l)
            if m.gyro_z is not None:
                buf.add(k, "gyro", (m.gyro_z,), m.stamp, slot, end, u)
            if m.applied_duty is not None and u <= buf.max_uncertainty:  # even when too old to fuse
                self.inputs.report(k, m.applied_duty, m.stamp, m.applied_span)
        if (math.isfinite(m.x) and math.isfinite(m.y) and math.isfinite(m.phi)
                and not (m.pose_dead_reckoned and self._fuses_encoders)):
            ps = m.stamp if m.pose_stamp is None else m.pose_stamp
            ps -= self._pose_delay
            slot = buf.slot_of(ps, ends, now, dt)
            buf.add(k, "pose", (m.x, m.y, m.phi), ps, slot, _slot_end(ends, slot))

    def consistency(self) -> dict[str, Any]:
        """The latest estimator step's consistency record of the robots that had an update, as the
        run log's /consistency topic holds it: {"<id>": {"nis": [n0, nR, nL], "innovation": 3 lists of 6
        (NaN where not measured), "dof": measured components, "r": the 6 R variances used}}."""
        est = self.estimator
        rows = est.dof.nonzero()[0]
        if not len(rows):
            return {}
        return {str(self.robots[k]): {"nis": est.nis[k].tolist(), "innovation": est.innovation[k].tolist(),
                                      "dof": int(est.dof[k]), "r": est.r_used[k].tolist()}
                for k in rows.tolist()}

    def tick(self, measurements: Mapping[int, Measurement | Sequence[Measurement] | None], dt: float
             ) -> dict[int, WheelCommand]:
        """One tick; measurements holds per robot what arrived since the last tick: None, one
        Measurement, or several (oldest first; e.g. two TELEMETRY bunched by arrival jitter)."""
        for r in measurements:
            if r not in self.index:
                raise TeamError(f"measurement for unknown robot {r!r}")
        self.tick_no += 1
        self.t += dt
        inputs = self.inputs
        alpha = min(dt / self.cfg.robot.motor.battery_filter_time, 1.0)
        arrived: list[Sequence[Measurement]] = []  # (B,) each row's samples, oldest first
        for r in self.robots:
            got = measurements.get(r)
            arrived.append(() if got is None else (got,) if isinstance(got, Measurement) else got)
        ms = [a[-1] if a else None for a in arrived]  # (B,) each row's newest measurement or None
        for k, m in enumerate(ms):
            if m is None:
                continue
            v = m.battery_voltage
            if v is not None and v > 0:
                if self._supply_seen[k]:
                    self.supply[k] += alpha * (v - self.supply[k])
                else:
                    self.supply[k] = v
                    self._supply_seen[k] = True
        inputs.push(self.duty, dt, self.supply, self.tick_no, self.t)
        ends = [(iv.tick, iv.t_end) for iv in inputs.fusion_window()]  # (tick, end time), the horizon first
        for k, batch in enumerate(arrived):
            for m in batch:
                self._buffer(k, m, ends, dt)
        inputs.apply_reports()  # what the robots report they applied beats what we sent
        sampled, newer = inputs.sampled(), inputs.newer()
        est = self.estimator
        ekf = self.cfg.estimator.ekf
        if sampled is not None:  # the window is full: the banks step at the horizon
            y = self.buffer.take(sampled.tick)
            flags = np.isfinite(y).any(axis=1)
            accept = self.link.accept
            for k in range(self.n):
                accept(k, sampled.t_end if flags[k] else None, sampled.t_end, sampled.tick)
            u_mean, u_end, dt_s = sampled.mean, sampled.end, sampled.dt
            d_mean, d_end = sampled.drive_mean, sampled.drive_end
            u_wheel, d_wheel = (u_mean, d_mean) if ekf.wheel_speed_average else (u_end, d_end)
            r_input = None if self._timing is None else input_variance(
                sampled.omega0, sampled.end, dt_s, self._timing[0], self._timing[1], self._rho)
            est.step(y, flags, u_mean, u_wheel, dt_s, d_mean, d_wheel, u_end, d_end, r_input)
        else:
            u_mean = self._zeros
        # θ̂ of the isolated wheel scales the model's wheel speeds (1 elsewhere), shape (B, 2)
        theta = est.bank.states()[:, 1:, 3]  # (B, 2) θ_R of the right filter, θ_L of the left one
        scale = np.where(est.isolated[:, None] == _WHEELS, theta, 1.0)
        if newer and sampled is not None:  # carry the estimate from the horizon to now
            poses = predict_pose(est.pose, scale, newer, self.cfg.robot.r, self.cfg.robot.L).tolist()
        else:
            poses = None
        loss = scale - 1.0
        average = ekf.wheel_speed_average
        model_now = (inputs.now + loss * inputs.now_drive).tolist()
        # the model's wheel speeds at each interval of the window, θ̂-scaled: (B, 2) lists per tick
        at_tick = {iv.tick: ((iv.mean + loss * iv.drive_mean) if average else (iv.end + loss * iv.drive_end)
                             ).tolist() for iv in inputs.fusion_window()}
        commands: dict[int, WheelCommand] = {}
        duties: list[tuple[float, float]] = []
        u_mean_list = u_mean.tolist()
        supply = self.supply.tolist()
        for k, r in enumerate(self.robots):
            diag = est.diagnosis(k)
            now = model_now[k]
            newest = self._newest_wheels[k]
            model = at_tick.get(newest[0]) if newest is not None else None
            if newest is not None and model is not None:  # measured speeds, carried forward by the model
                then = model[k]
                eta_out = (newest[1] + now[0] - then[0], newest[2] + now[1] - then[1])
            else:  # predicted: healthy response scaled by θ̂ of the isolated wheel
                eta_out = (now[0], now[1])
            agent = self._agent_rows[k]
            cmd = agent.tick(diag, eta_out, dt, None if poses is None else poses[k], supply[k])
            commands[r] = cmd
            duties.append((cmd.duty_right / DUTY_STEPS, cmd.duty_left / DUTY_STEPS) if cmd.enable
                          else (0.0, 0.0))
            um = u_mean_list[k]
            self.diagnostics[r] = RobotDiagnostics(diag, agent.status, (um[0], um[1]))
        self.duty = np.array(duties)
        self.bus.deliver()
        return commands


def _slot_end(ends: list[tuple[int, float]], slot: int) -> float:
    """The end time of slot's interval (NaN for the out-of-window answers -1, -2)."""
    for tick, t_end in ends:
        if tick == slot:
            return t_end
    return math.nan
