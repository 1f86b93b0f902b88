"""Closed-loop harness: TeamController + sim_robot.physics in-process, seeded sensor noise and drops.

Not a test module.  The harness owns the truth (physics states, faults) and hands the controller
only noisy measurements, exactly as a runtime would.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from host.control.formation import robot_reference
from host.team.config import TeamControllerConfig
from host.team.controller import Measurement, TeamController
from sim_robot.physics import RobotParams, RobotState, step_robot


@dataclass(frozen=True)
class Fault:
    robot: int
    wheel: str  # "right" or "left"
    theta: float  # effectiveness after the fault
    start: float  # s
    end: float = math.inf  # s; the fault disappears afterwards


def gilbert_elliott_mask(rng: np.random.Generator, n_ticks: int, loss: float,
                         burst_ticks: float) -> np.ndarray:
    """True where a packet is lost; two-state chain, all lost in Bad, none in Good.

    Mean burst length burst_ticks (p_BG = 1/burst_ticks) and stationary loss fraction `loss`
    (p_GB = loss p_BG / (1 − loss)).  Shape (n_ticks,).
    """
    p_bg = 1.0 / burst_ticks
    p_gb = loss * p_bg / (1.0 - loss)
    u = rng.random(n_ticks)
    out = np.zeros(n_ticks, dtype=bool)
    bad = False
    for k in range(n_ticks):
        bad = (u[k] >= p_bg) if bad else (u[k] < p_gb)
        out[k] = bad
    return out


@dataclass
class RunResult:
    t: np.ndarray  # (T,)
    states: dict[int, list[RobotState]]
    detected_at: dict[int, float | None]  # first time each robot's estimator reported detection
    isolated_at: dict[int, tuple[float, int] | None]
    zeta: dict[int, np.ndarray]  # (T,) ζ̂ per robot
    theta_hat: dict[int, np.ndarray]  # (T, 2)
    p_fault: dict[int, np.ndarray]  # (T,) 1 − σ_0 per robot
    path_rate: np.ndarray  # (T,) ds/dt of robot 1's clock
    formation_error: np.ndarray  # (T,) max over member pairs of |(p_i − p_j) − (r_i − r_j)|
    tracking_error: np.ndarray  # (T,) max over members of |p_i − r_i|
    excluded: dict[int, float | None]  # when each robot was excluded
    members: list[tuple[int, ...]]  # (T,) robot 1's member view... of the first non-excluded robot
    final_reference_error: dict[int, float] = field(default_factory=dict)  # |p_i − final slot| at the end
    gaps: dict[int, int] = field(default_factory=dict)
    fusion: dict[int, dict[str, int]] = field(default_factory=dict)  # the fusion buffer's counters
    gyro_bias: dict[int, float] = field(default_factory=dict)  # b̂ of the fault-free filter at the end
    nis: dict[int, np.ndarray] = field(default_factory=dict)  # (T, 2): NIS of the fault-free filter, dof


def run(cfg: TeamControllerConfig, duration: float, seed: int, faults: tuple[Fault, ...] = (),
        robots: tuple[int, ...] = (1, 2, 3, 4), dt: float = 0.01, loss: float = 0.0,
        burst_ticks: float = 5.0, wheel_noise: float = 0.05,
        params: RobotParams | None = None, metrics: bool = True, downlink_loss: float = 0.0,
        report_applied: bool = True, latency_ticks: int = 0, encoder_speeds: bool = False,
        report_battery: bool = True, gyro_noise: float = 0.0005, gyro_bias: float = 0.003,
        pose_every: int = 1, pose_delay_ticks: int = 0) -> RunResult:
    """Run the team for duration seconds; metrics=False skips the formation-error bookkeeping.

    downlink_loss drops commands (Gilbert-Elliott, same burst length): a robot then keeps applying
    the last command it received; report_applied tells the controller what was applied.
    latency_ticks delivers each sample that many ticks late (stamped with its own time), as the
    radio's ACK payloads do.  encoder_speeds reports the mean wheel speed over the last tick
    (wheel-angle difference / dt, as encoder counts give it) instead of the instantaneous one.
    report_battery sends the battery voltage (params.motor.v_supply, in the protocol's 50 mV steps).
    Every sample carries the gyro's yaw rate (true rate + gyro_bias + N(0, gyro_noise²), from its own
    random stream); the pose comes every pose_every ticks (0: never, no localisation), pose_delay_ticks
    after it was measured (stamped with its own time), in the measurement of the tick it arrives.
    """
    params = params or RobotParams()
    rng = np.random.default_rng(seed)
    rng_gyro = np.random.default_rng([seed, 6])
    ctl = TeamController(list(robots), cfg)
    pose_queue: dict[int, list[tuple[int, float, float, float, float]]] = {r: [] for r in robots}
    rho = params.r / (2.0 * params.L)
    n_ticks = round(duration / dt)
    sd = np.sqrt([cfg.estimator.ekf.r_xy, cfg.estimator.ekf.r_xy, cfg.estimator.ekf.r_phi])
    drops = {r: (gilbert_elliott_mask(rng, n_ticks, loss, burst_ticks) if loss > 0 else
                 np.zeros(n_ticks, dtype=bool)) for r in robots}
    cmd_drops = {r: (gilbert_elliott_mask(rng, n_ticks, downlink_loss, burst_ticks) if downlink_loss > 0
                     else np.zeros(n_ticks, dtype=bool)) for r in robots}
    applied = dict.fromkeys(robots, (0.0, 0.0))
    # when the command being applied was received (its tick's time): a sample reports its duty over
    # (since, stamp), as host.runtime.input_gate.AppliedDuty does (not "since the previous report":
    # after a burst of lost samples the robot did not apply its last duty over the whole burst)
    since = dict.fromkeys(robots, 0.0)
    states: dict[int, RobotState] = {}
    battery = round(params.motor.v_supply / 0.05) * 0.05
    for r in robots:
        ref = robot_reference(ctl.path, 0.0, 1.0, ctl.agents[r].offset())
        states[r] = RobotState(ref.x, ref.y, ref.phi, 0.0, 0.0)
    hist = {r: [] for r in robots}
    initial = dict(states)
    delayed: dict[int, list[tuple[RobotState, tuple[float, float], float, float, float]]] = {
        r: [] for r in robots}
    det: dict[int, float | None] = dict.fromkeys(robots)
    iso: dict[int, tuple[float, int] | None] = dict.fromkeys(robots)
    exc: dict[int, float | None] = dict.fromkeys(robots)
    zeta = {r: np.zeros(n_ticks) for r in robots}
    theta = {r: np.zeros((n_ticks, 2)) for r in robots}
    pf = {r: np.zeros(n_ticks) for r in robots}
    nis = {r: np.full((n_ticks, 2), np.nan) for r in robots}
    rate = np.zeros(n_ticks)
    ferr = np.zeros(n_ticks)
    terr = np.zeros(n_ticks)
    members_hist = []
    ts = np.arange(1, n_ticks + 1) * dt
    for k in range(n_ticks):
        t = ts[k]
        meas: dict[int, Measurement | None] = {}
        for r in robots:
            noise = rng.standard_normal(5)
            st = states[r]
            if encoder_speeds:
                prev = hist[r][-2] if len(hist[r]) >= 2 else (initial[r] if hist[r] else None)
                if prev is None:
                    w_r, w_l = st.omega_r, st.omega_l
                else:
                    w_r = (st.wheel_angle_r - prev.wheel_angle_r) / dt
                    w_l = (st.wheel_angle_l - prev.wheel_angle_l) / dt
                st = replace(st, omega_r=w_r, omega_l=w_l)
            gz = (rho * (states[r].omega_r - states[r].omega_l) + gyro_bias
                  + gyro_noise * rng_gyro.standard_normal())
            if pose_every and k % pose_every == 0:  # measured now, arrives pose_delay_ticks later
                pose_queue[r].append((k + pose_delay_ticks, st.x + sd[0] * noise[0], st.y + sd[1] * noise[1],
                                      math.remainder(st.phi + sd[2] * noise[2], 2 * math.pi), t))
            delayed[r].append((st, applied[r], since[r], t, gz))
            pose = (math.nan, math.nan, math.nan, None)
            while pose_queue[r] and pose_queue[r][0][0] <= k:
                _, px, py, pphi, pt = pose_queue[r].pop(0)
                pose = (px, py, pphi, pt)
            if len(delayed[r]) <= latency_ticks:
                meas[r] = None
                continue
            st, app, app_since, stamp, gz = delayed[r].pop(0)
            if drops[r][k]:
                meas[r] = None
                continue
            meas[r] = Measurement(pose[0], pose[1], pose[2],
                                  st.omega_r + wheel_noise * noise[3], st.omega_l + wheel_noise * noise[4],
                                  stamp, battery if report_battery else None, app if report_applied else None,
                                  gyro_z=gz, pose_stamp=pose[3],
                                  applied_span=(app_since, stamp) if report_applied else None)
        cmds = ctl.tick(meas, dt)
        for r in robots:
            th = {"right": 1.0, "left": 1.0}
            for f in faults:
                if f.robot == r and f.start <= t < f.end:
                    th[f.wheel] = f.theta
            c = cmds[r]
            if not cmd_drops[r][k]:
                applied[r] = (c.duty_right / 255.0, c.duty_left / 255.0) if c.enable else (0.0, 0.0)
                since[r] = t
            dr, dl = applied[r]
            states[r] = step_robot(states[r], dr, dl, params, dt, th["right"], th["left"])
            hist[r].append(states[r])
            d = ctl.diagnostics[r]
            if d.diagnosis.detected and det[r] is None:
                det[r] = t
            if d.diagnosis.isolated and iso[r] is None:
                iso[r] = (t, d.diagnosis.isolated)
            if d.status is not None and d.status.excluded and exc[r] is None:
                exc[r] = t
            zeta[r][k] = d.diagnosis.zeta
            theta[r][k] = d.diagnosis.theta_hat
            pf[r][k] = d.diagnosis.p_fault
            i = ctl.index[r]
            nis[r][k] = (ctl.estimator.nis[i, 0], ctl.estimator.dof[i])
        live = [r for r in robots if not ctl.agents[r].excluded]
        if live and not metrics:
            rate[k] = ctl.agents[live[0]].clock.rate
        elif live:
            st0 = ctl.agents[live[0]].status
            assert st0 is not None
            rate[k] = ctl.agents[live[0]].clock.rate
            members_hist.append(st0.members)
            refs = {}
            for r in st0.members:
                s = ctl.agents[r].status
                if s is not None and s.reference is not None:
                    refs[r] = (s.reference.x, s.reference.y)
            pos = {r: (states[r].x, states[r].y) for r in refs}
            # the reference is for tick k's time; the state has advanced by dt since: compare at the
            # same instant by using the state before the step (stored in hist[-2]) when available
            for r in refs:
                if len(hist[r]) >= 2:
                    pos[r] = (hist[r][-2].x, hist[r][-2].y)
            terr[k] = max((math.hypot(pos[r][0] - refs[r][0], pos[r][1] - refs[r][1]) for r in refs),
                          default=0.0)
            ids = sorted(refs)
            worst = 0.0
            for a in range(len(ids)):
                for b in range(a + 1, len(ids)):
                    i, j = ids[a], ids[b]
                    dx = (pos[i][0] - pos[j][0]) - (refs[i][0] - refs[j][0])
                    dy = (pos[i][1] - pos[j][1]) - (refs[i][1] - refs[j][1])
                    worst = max(worst, math.hypot(dx, dy))
            ferr[k] = worst
    final = {}
    for r in robots:
        a = ctl.agents[r]
        if a.excluded:
            continue
        ref = robot_reference(ctl.path, a.clock.s, 0.0, a.offset())
        final[r] = math.hypot(states[r].x - ref.x, states[r].y - ref.y)
    return RunResult(ts, hist, det, iso, zeta, theta, pf, rate, ferr, terr, exc, members_hist, final,
                     {r: ctl.link.gap_count[ctl.index[r]] for r in robots},
                     {r: ctl.buffer.counters[ctl.index[r]].as_dict() for r in robots},
                     {r: float(ctl.estimator.bank.states()[ctl.index[r], 0, 4]) for r in robots}, nis)
