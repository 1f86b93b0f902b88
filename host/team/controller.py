"""The team controller's per-tick entry point: measurements in, wheel commands out.

    ctl = TeamController([1, 2, 3, 4], TeamControllerConfig())
    commands = ctl.tick({1: Measurement(...), 2: None, ...}, dt=0.01)   # dict[id, WheelCommand]
    ctl.diagnostics[2]                                                   # RobotDiagnostics for logging

Per tick: (1) the healthy-motor twin integrates the previous commands (or, where a measurement
reports it, the duty the robot actually applied: a lost or expired command must not look like a
fault) over dt into η_in;
(2) the link monitor decides which measurements are usable (missing / stale ones are gaps);
(3) the fault estimator steps all robots (batched; row i sees only robot i's data) at the samples'
time, ``link.latency_ticks`` ticks ago, and the pose and wheel speeds are carried forward to now
(host.estimation.latency);
(4) each robot's agent runs on its own diagnosis and its bus inbox and publishes its message;
(5) the bus delivers, so every agent sees the same messages next tick.
No clock is read: time is the sum of the dt arguments, and Measurement.stamp is on the same scale.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from host.control.dynamics import WheelDynamics
from host.control.motor_model import DUTY_STEPS, HealthyMotorTwin
from host.errors import TeamError
from host.estimation.estimator import LEFT_WHEEL, RIGHT_WHEEL, Diagnosis, FaultEstimator
from host.estimation.latency import DelayedInputs, predict_pose
from host.estimation.link import LinkMonitor
from host.team.agent import AgentStatus, RobotAgent, WheelCommand
from host.team.bus import Bus, InProcessBus
from host.team.config import TeamControllerConfig
from host.team.graph import TeamGraph
from host.team.rebase import nearest_path_parameter

_WHEELS = np.array([RIGHT_WHEEL, LEFT_WHEEL])  # (2,) the isolation that scales column 0, 1 of (B, 2)


@dataclass(frozen=True)
class Measurement:
    """One robot's telemetry as the estimator uses it (dead-reckoned pose, encoder wheel speeds)."""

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
        self.bus = bus if bus is not None else InProcessBus(self.robots)
        self.path = cfg.trajectory.build()
        self.graph = TeamGraph(self.robots, cfg.graph)
        dyn = WheelDynamics.from_config(cfg.robot)
        self.twin = HealthyMotorTwin(n, cfg.robot.motor, dyn)
        self.inputs = DelayedInputs(self.twin, n, cfg.estimator.link.latency_ticks)
        self._zeros = np.zeros((n, 2))
        self.supply = np.full(n, cfg.robot.motor.v_supply)  # (B,) low-passed battery voltages, V
        self._supply_seen = [False] * n  # the first report sets the filter, later ones low-pass
        self.estimator = FaultEstimator(n, cfg.estimator, cfg.robot.r, cfg.robot.L)
        self.link = LinkMonitor(n, cfg.estimator.link)
        self.agents = {r: RobotAgent(r, self.robots, cfg, self.bus, self.path, self.graph)
                       for r in self.robots}
        self._agent_rows = [self.agents[r] for r in self.robots]  # the agents in row order
        self.duty = np.zeros((n, 2))  # (B, 2) last commanded duties as fractions, (right, left)
        self.t = 0.0
        self.tick_no = 0
        self.diagnostics: dict[int, RobotDiagnostics] = {}
        self._dim_y = self.estimator.dim_y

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
        self.estimator.initialised[self.index[robot]] = False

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

    def tick(self, measurements: Mapping[int, Measurement | None], dt: float) -> dict[int, WheelCommand]:
        for r in measurements:
            if r not in self.index:
                raise TeamError(f"measurement for unknown robot {r!r}")
        self.tick_no += 1
        self.t += dt
        inputs = self.inputs
        alpha = min(dt / self.cfg.robot.motor.battery_filter_time, 1.0)
        ms = [measurements.get(r) for r in self.robots]  # (B,) each row's measurement or None
        reported: list[tuple[int, tuple[float, float]]] = []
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
            if m.applied_duty is not None:
                reported.append((k, m.applied_duty))
        inputs.push(self.duty, dt, self.supply)
        changed = False
        for k, duty in reported:  # what the robots report they applied beats what we sent
            changed = inputs.override(k, duty) or changed
        if changed:
            inputs.reintegrate()
        sampled, newer = inputs.sampled(), inputs.newer()
        zeros = self._zeros
        if sampled is None:
            u_mean = u_end = d_mean = d_end = zeros
            dt_s = dt
        else:
            u_mean, u_end, dt_s = sampled.mean, sampled.end, sampled.dt
            d_mean, d_end = sampled.drive_mean, sampled.drive_end
        rows: list[tuple[float, ...]] = []
        flags: list[bool] = []
        nan_row = (math.nan,) * self._dim_y
        accept, tick_no, dim = self.link.accept, self.tick_no, self._dim_y
        t_sample = self.t - sum(iv.dt for iv in newer)
        for k, m in enumerate(ms):
            if m is not None and accept(k, m.stamp, t_sample, tick_no):
                rows.append((m.x, m.y, m.phi, m.omega_r, m.omega_l) if dim == 5 else (m.x, m.y, m.phi))
                flags.append(True)
            else:
                if m is None:
                    accept(k, None, t_sample, tick_no)
                rows.append(nan_row)
                flags.append(False)
        est = self.estimator
        average = self.cfg.estimator.ekf.wheel_speed_average
        u_wheel, d_wheel = (u_mean, d_mean) if average else (u_end, d_end)
        est.step(np.array(rows), np.array(flags), u_mean, u_wheel, dt_s, d_mean, d_wheel)
        # θ̂ of the isolated wheel scales the model's wheel speeds (1 elsewhere), shape (B, 2)
        theta = est.bank.states()[:, 1:, 3]  # (B, 2) θ_R of the right filter, θ_L of the left one
        scale = np.where(est.isolated[:, None] == _WHEELS, theta, 1.0)
        if newer:  # carry the estimate from the sample's time to now
            poses = predict_pose(est.pose, scale, newer, self.cfg.robot.r, self.cfg.robot.L).tolist()
        else:
            poses = None
        loss = scale - 1.0
        model_now = (inputs.now + loss * inputs.now_drive).tolist()
        model_sampled = (u_wheel + loss * d_wheel).tolist()
        commands: dict[int, WheelCommand] = {}
        duties: list[tuple[float, float]] = []
        u_mean_list = u_mean.tolist()
        supply = self.supply.tolist()
        for k, r in enumerate(self.robots):
            diag = est.diagnosis(k)
            m = ms[k]
            now = model_now[k]
            if flags[k] and m is not None:  # measured speeds, carried forward by the model's change
                then = model_sampled[k]
                eta_out = (m.omega_r + now[0] - then[0], m.omega_l + now[1] - then[1])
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
