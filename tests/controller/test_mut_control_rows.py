"""host/control's scalar and batched arithmetic, row by row, and the team paths' own derivatives.

Cheap, seeded checks written for the mutation run (bench/mutation.py, issue 20): the closed-loop
missions of test_batch_equivalence.py compare the two implementations too, but cost seconds per
mutant; these take milliseconds and reach the branches a mission rarely does (a wheel at rest with
and without a direction hint, both clamps of the torque and the duty, a rate-limited wheel either
way, anti-windup and compensation off, calibrated wheels, a path that has ended on some rows only).
Every scalar function must equal its batched twin to the last bit on every row (the batched code's
promise, host/control/batch.py), and each path's dx, ddx, ψ and ψ' must be the finite-difference
derivatives of its own x, dx and ψ (a sign or factor slip in one of them breaks that).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from host.control import batch
from host.control.config import MotorModelConfig, RobotModelConfig, SmcConfig, TrackerConfig
from host.control.dynamics import WheelDynamics
from host.control.formation import FormationConfig, RobotReference, assign_offset, robot_reference
from host.control.motor_model import WheelMotor, WheelParams, duty_for_torque, quantise_duty
from host.control.smc import DistributedSmc, duty_bounds, sat
from host.control.tracker import kanayama, wheel_speeds
from host.control.trajectory import CirclePath, LinePath, PathClock, TrajectoryConfig, WaypointPath
from host.errors import ConfigError

RNG_SEED = 20


def _rows(n: int = 64) -> np.random.Generator:
    return np.random.default_rng(RNG_SEED + n)


def test_ieee_remainder_matches_math_remainder_on_ties_signs_and_large_values() -> None:
    y = 2 * math.pi
    x = np.array([0.0, -0.0, math.pi, -math.pi, 3 * math.pi, -3 * math.pi, 1.0, -1.0, 7.0, -7.0, 1e6, -1e6,
                  0.5 * y, 1.5 * y, 2.5 * y, -2.5 * y, 6.0, 6.5, -6.5])
    got = batch.ieee_remainder(x, y)
    want = [math.remainder(v, y) for v in x.tolist()]
    assert got.tolist() == want
    assert [math.copysign(1.0, v) for v in got.tolist()] == [math.copysign(1.0, v) for v in want]
    halves = np.array([0.5, 1.5, 2.5, 3.5, -0.5, -1.5, -2.5])
    assert batch.ieee_remainder(halves, 1.0).tolist() == [math.remainder(v, 1.0) for v in halves.tolist()]


@pytest.mark.parametrize("kind", ["line", "circle", "circle-cw", "waypoints"])
def test_batched_references_equal_robot_reference_on_every_row(kind: str) -> None:
    cfgs = {"line": TrajectoryConfig(kind="line", speed=0.2, length=0.5, heading=0.7, x0=0.3, y0=-0.2),
            "circle": TrajectoryConfig(kind="circle", radius=1.2, speed=0.25, duration=9.0),
            "circle-cw": TrajectoryConfig(kind="circle", radius=0.8, speed=0.2, ccw=False, start_angle=0.4),
            "waypoints": TrajectoryConfig(kind="waypoints", speed=0.3,
                                          waypoints=((0.0, 0.0), (1.0, 0.2), (1.5, 1.0), (0.5, 1.4)))}
    path = cfgs[kind].build()
    rng = _rows()
    n = 40
    s = rng.uniform(-0.5, min(path.duration, 20.0) + 1.0, n)
    s[:3] = path.duration + 0.5 if math.isfinite(path.duration) else s[:3]  # ended rows (finite paths)
    rate = rng.uniform(0.0, 1.0, n)
    fwd, left = rng.uniform(-0.5, 0.5, n), rng.uniform(-0.5, 0.5, n)
    fwd[3], left[3] = 0.0, 0.0
    samples = [path.sample(v) for v in s.tolist()]
    f = [np.array([getattr(p, name) for p in samples]) for name in
         ("x", "y", "dx", "dy", "ddx", "ddy", "psi", "psi_rate", "psi_acc")]
    got = batch.references(batch.PathArrays(*f, np.cos(f[6]), np.sin(f[6])), rate, fwd, left)
    for k in range(n):
        want = robot_reference(path, float(s[k]), float(rate[k]), (float(fwd[k]), float(left[k])))
        row = (got.x[k], got.y[k], got.phi[k], got.v[k], got.omega[k])
        assert row == (want.x, want.y, want.phi, want.v, want.omega), (kind, k)
    # all rows at one s (floats, the common case) and all moving: the fast return
    p = path.sample(0.3)
    one = batch.references(batch.PathArrays(p.x, p.y, p.dx, p.dy, p.ddx, p.ddy, p.psi, p.psi_rate, p.psi_acc,
                                            math.cos(p.psi), math.sin(p.psi)), rate, fwd, left)
    for k in range(n):
        want = robot_reference(path, 0.3, float(rate[k]), (float(fwd[k]), float(left[k])))
        assert (one.x[k], one.y[k], one.phi[k], one.v[k], one.omega[k]) == (
            want.x, want.y, want.phi, want.v, want.omega), (kind, k)


def test_an_ended_path_holds_its_heading_with_zero_speed_and_turn() -> None:
    path = LinePath(0.0, 0.0, 0.5, 0.2, length=1.0)
    ref = robot_reference(path, path.duration + 1.0, 1.0, (0.1, -0.2))
    assert (ref.phi, ref.v, ref.omega) == (0.5, 0.0, 0.0)
    c, s = math.cos(0.5), math.sin(0.5)
    assert ref.x == pytest.approx(1.0 * c + (c * 0.1 + s * 0.2))
    assert ref.y == pytest.approx(1.0 * s + (s * 0.1 - c * 0.2))


def test_batched_tracker_and_inverse_kinematics_equal_the_scalar_ones() -> None:
    rng = _rows()
    n = 64
    cfg = TrackerConfig()
    ref = batch.References(rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-4, 4, n),
                           rng.uniform(-0.3, 0.5, n), rng.uniform(-2, 2, n))
    x, y, phi = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-7, 7, n)
    v, w = batch.kanayama(ref, x, y, phi, cfg)
    for k in range(n):
        r = RobotReference(float(ref.x[k]), float(ref.y[k]), float(ref.phi[k]), float(ref.v[k]),
                           float(ref.omega[k]))
        assert (v[k], w[k]) == kanayama(r, float(x[k]), float(y[k]), float(phi[k]), cfg), k
    assert np.any(v == cfg.v_max) and np.any(v == -cfg.v_max)  # both clamps were reached
    vv, ww = rng.uniform(-0.4, 0.4, n), rng.uniform(-8, 8, n)
    vv[:4], ww[:4] = 0.0, 0.0
    wr, wl = batch.wheel_speeds(vv, ww, 0.033, 0.07, 9.5)
    for k in range(n):
        assert (wr[k], wl[k]) == wheel_speeds(float(vv[k]), float(ww[k]), 0.033, 0.07, 9.5), k
    assert np.max(np.maximum(np.abs(wr), np.abs(wl))) == pytest.approx(9.5)
    # under the limit: the plain inverse kinematics, no scaling
    assert wheel_speeds(0.1, 1.0, 0.033, 0.07, 9.5) == ((0.1 + 0.07) / 0.033, (0.1 - 0.07) / 0.033)
    lo_r, lo_l = batch.wheel_speeds(np.array([0.1]), np.array([1.0]), 0.033, 0.07, 9.5)
    assert (lo_r[0], lo_l[0]) == ((0.1 + 0.07) / 0.033, (0.1 - 0.07) / 0.033)


def _wheels() -> WheelParams:
    return WheelParams(WheelMotor(0.14, 0.012, 0.003, 6.2), WheelMotor(0.16, 0.009, 0.001, 5.8))


@pytest.mark.parametrize("calibrated", [False, True])
def test_batched_duty_for_torque_equals_the_scalar_one(calibrated: bool) -> None:
    rng = _rows()
    n = 64
    motor = MotorModelConfig()
    tau = rng.uniform(-0.2, 0.2, n)
    omega = rng.uniform(-10, 10, n)
    omega[:8] = 0.0
    hint = rng.uniform(-1, 1, n)
    hint[:4] = 0.0
    theta = rng.uniform(0.2, 1.0, n)
    supply = rng.uniform(5.0, 7.0, n)
    wm = _wheels().right
    table = batch.wheel_table(n, motor, [WheelParams(wm, wm)] * n)[:, 0, :] if calibrated else None
    got = batch.duty_for_torque(tau, omega, motor, theta, hint, supply, table)
    for k in range(n):
        want = duty_for_torque(float(tau[k]), float(omega[k]), motor, float(theta[k]), float(hint[k]),
                               float(supply[k]), wm if calibrated else None)
        assert got[k] == want, k
    assert np.any(got == 1.0) and np.any(got == -1.0) and np.any(np.abs(got) < 1.0)


def test_the_scalar_duty_for_torque_by_hand() -> None:
    motor = MotorModelConfig()
    g = motor.k_t * motor.v_supply / motor.r_a
    # at rest: the Coulomb sign from the hint; no hint: no friction
    assert duty_for_torque(0.01, 0.0, motor, 1.0, 1.0) == pytest.approx((0.01 + motor.tau_coulomb) / g)
    assert duty_for_torque(0.01, 0.0, motor, 1.0, -1.0) == pytest.approx((0.01 - motor.tau_coulomb) / g)
    assert duty_for_torque(0.01, 0.0, motor, 1.0, 0.0) == pytest.approx(0.01 / g)
    # moving: damping and friction of the speed's sign, divided by θ, at the nominal or given supply
    want = (0.01 - motor.damping * 2.0 - motor.tau_coulomb) / (g * 0.5)
    assert duty_for_torque(0.01, -2.0, motor, 0.5) == pytest.approx(want)
    assert duty_for_torque(0.01, -2.0, motor, 0.5, 0.0, 3.0) == pytest.approx(
        (0.01 - motor.damping * 2.0 - motor.tau_coulomb) / (motor.k_t * 3.0 / motor.r_a * 0.5))
    wm = _wheels().left
    assert duty_for_torque(0.01, 1.0, motor, 1.0, 0.0, None, wm) == pytest.approx(
        (0.01 + wm.damping + wm.tau_coulomb) / (wm.drive_gain * motor.v_supply / wm.v_ref))
    assert duty_for_torque(5.0, 0.0, motor) == 1.0 and duty_for_torque(-5.0, 0.0, motor) == -1.0


def test_duty_bounds_and_quantisation_batched_and_scalar() -> None:
    last = np.array([[0, 0], [255, -255], [120, -120], [-30, 40], [99, -101], [254, 1]])
    for step in (1, 50, 100, 255, 509):
        lo, hi = batch.duty_bounds(last, step)  # type: ignore[misc]
        for k, (a, b) in enumerate(last.tolist()):
            want = duty_bounds((a, b), step, 255)
            assert want is not None
            assert ((lo[k, 0], hi[k, 0]), (lo[k, 1], hi[k, 1])) == want, (step, k)
    assert batch.duty_bounds(last, 510) is None and duty_bounds((0, 0), 510, 255) is None
    # braking towards 0 is never limited, the far side is limited by max_step
    assert duty_bounds((200, -200), 100, 255) == ((0.0, 1.0), (-1.0, 0.0))
    assert duty_bounds((10, 0), 100, 255) == ((-90 / 255, 110 / 255), (-100 / 255, 100 / 255))
    d = np.array([-1.2, -1.0, -0.5 / 255, 0.4 / 255, 0.6 / 255, 0.5, 1.0, 1.3, 254.5 / 255])
    assert batch.quantise_duty(d).tolist() == [quantise_duty(float(v)) for v in d]
    assert [quantise_duty(float(v)) for v in d] == [-255, -255, 0, 0, 1, 128, 255, 255, 254]
    assert (sat(-3.0), sat(-1.0), sat(0.25), sat(1.0), sat(2.0)) == (-1.0, -1.0, 0.25, 1.0, 1.0)


def _smc_case(cfg: SmcConfig, calibrated: bool, bounded: bool, n: int = 6, ticks: int = 40) -> None:
    dyn = WheelDynamics.from_config(RobotModelConfig())
    motor = MotorModelConfig()
    wheels = [(_wheels() if calibrated and k % 2 else None) for k in range(n)]
    bank = batch.SmcBank(n, cfg, dyn, motor, wheels)
    scalars = [DistributedSmc(cfg, dyn, motor, wheels[k]) for k in range(n)]
    rng = np.random.default_rng(7 + calibrated + 2 * bounded)
    last = np.zeros((n, 2), dtype=np.int64)
    rows = np.arange(n)
    saturated = clamped = 0
    for t in range(ticks):
        dt = 0.01 if t % 3 else 0.013
        eta_out = rng.uniform(-9, 9, (n, 2))
        eta_out[0] = 0.0
        eta_ref = rng.uniform(-9, 9, (n, 2))
        e = rng.uniform(-3, 3, (n, 2)) * (3.0 if t % 5 == 0 else 0.3)
        gamma = rng.uniform(-2, 2, (n, 2))
        theta = rng.uniform(0.0, 1.2, (n, 2))
        supply = rng.uniform(5.0, 7.0, n)
        if t == 20:
            bank.reset(2)
            scalars[2].reset()
        bounds = batch.duty_bounds(last, cfg.max_duty_step) if bounded else None
        out = bank.step(rows, eta_out, eta_ref, e, gamma, theta, dt, supply, bounds)
        for k in range(n):
            sb = duty_bounds((int(last[k, 0]), int(last[k, 1])), cfg.max_duty_step, 255) if bounded else None
            want = scalars[k].step((eta_out[k, 0], eta_out[k, 1]), (eta_ref[k, 0], eta_ref[k, 1]),
                                   (e[k, 0], e[k, 1]), (gamma[k, 0], gamma[k, 1]), (theta[k, 0], theta[k, 1]),
                                   dt, float(supply[k]), sb)
            assert (out.duty[k, 0], out.duty[k, 1]) == want.duty, (t, k)
            assert (out.torque[k, 0], out.torque[k, 1]) == want.torque, (t, k)
            assert (bank.int_e[k, 0], bank.int_e[k, 1]) == tuple(scalars[k].int_e), (t, k)
            assert (bank.int_g[k, 0], bank.int_g[k, 1]) == tuple(scalars[k].int_g), (t, k)
        saturated += int(np.sum(np.abs(out.duty) >= 1.0))
        if bounds is not None:
            clamped += int(np.sum((out.duty == bounds[0]) | (out.duty == bounds[1])))
        last = batch.quantise_duty(out.duty)
    if bounded:  # the rate limit bound some wheels (a clamped wheel's integrals are held)
        assert clamped > 0
    else:  # some duties saturated (their integrals are held with anti-windup)
        assert saturated > 0


@pytest.mark.parametrize(("compensate", "anti_windup"), [(True, True), (False, True), (True, False)])
@pytest.mark.parametrize("calibrated", [False, True])
def test_the_smc_bank_equals_one_distributed_smc_per_robot(compensate: bool, anti_windup: bool,
                                                          calibrated: bool) -> None:
    cfg = replace(SmcConfig(), compensate_effectiveness=compensate, anti_windup=anti_windup, max_duty_step=60)
    _smc_case(cfg, calibrated, bounded=True)
    _smc_case(replace(cfg, max_duty_step=510), calibrated, bounded=False)


def test_the_smc_by_hand_one_tick() -> None:
    """One tick against docs/model.md §7's formulas, computed here independently."""
    cfg = replace(SmcConfig(), anti_windup=True)
    robot = RobotModelConfig()
    dyn = WheelDynamics.from_config(robot)
    motor = MotorModelConfig()
    smc = DistributedSmc(cfg, dyn, motor)
    dt = 0.02
    e, g = (0.1, -0.05), (0.02, 0.01)
    smc.step((1.0, 2.0), (1.5, 2.5), e, g, (1.0, 1.0), dt)  # first tick: no reference derivative
    out = smc.step((1.0, 2.0), (1.7, 2.4), e, g, (0.5, 1.0), dt)
    ie = [2 * x * dt for x in e]
    ig = [2 * x * dt for x in g]
    rd = ((1.7 - 1.5) / dt, (2.4 - 2.5) / dt)
    s = [cfg.C * e[i] + cfg.lam * ie[i] + cfg.beta * ig[i] for i in range(2)]
    a = [rd[i] - (cfg.lam * e[i] + cfg.beta * g[i] + cfg.K * sat(s[i] / cfg.phi)) / cfg.C for i in range(2)]
    gv = dyn.cv * dyn.rho * (1.0 - 2.0)
    tau = [gv * 2.0 + dyn.m11 * a[0] + dyn.m12 * a[1], -gv * 1.0 + dyn.m12 * a[0] + dyn.m11 * a[1]]
    tau = [min(max(x, -cfg.tau_limit), cfg.tau_limit) for x in tau]
    assert out.surface == pytest.approx(tuple(s), rel=1e-12)
    assert out.torque == pytest.approx(tuple(tau), rel=1e-12)
    want = (duty_for_torque(tau[0], 1.0, motor, 0.5, 1.7), duty_for_torque(tau[1], 2.0, motor, 1.0, 2.4))
    assert out.duty == pytest.approx(want, rel=1e-12)
    m = 2 * robot.m_w + robot.m_c
    inertia = robot.I_c + robot.m_c * robot.d ** 2 + 2 * robot.m_w * robot.L ** 2 + 2 * robot.I_m
    k = robot.r ** 2 / (4 * robot.L ** 2)
    assert dyn.m11 == pytest.approx(k * (m * robot.L ** 2 + inertia) + robot.I_w, rel=1e-12)
    assert dyn.m12 == pytest.approx(k * (m * robot.L ** 2 - inertia), rel=1e-12)
    assert dyn.cv == pytest.approx(robot.r ** 2 * robot.m_c * robot.d / (2 * robot.L), rel=1e-12)
    assert dyn.rho == pytest.approx(robot.r / (2 * robot.L), rel=1e-12)
    assert dyn.mass_times(1.0, 2.0) == (dyn.m11 + 2 * dyn.m12, dyn.m12 + 2 * dyn.m11)
    g2 = dyn.cv * dyn.rho * (3.0 - 1.0)
    assert dyn.coriolis_times(3.0, 1.0) == (g2 * 1.0, -g2 * 3.0)
    # θ̂ below theta_min is raised to it for the compensation; above 1 it is 1
    low = DistributedSmc(cfg, dyn, motor)
    ref = DistributedSmc(cfg, dyn, motor)
    a1 = low.step((0.0, 0.0), (0.0, 0.0), (0.01, 0.01), (0.0, 0.0), (0.0, 1.7), dt)
    a2 = ref.step((0.0, 0.0), (0.0, 0.0), (0.01, 0.01), (0.0, 0.0), (cfg.theta_min, 1.0), dt)
    assert a1.duty == a2.duty


def _derivative(f, s: float, h: float = 1e-6) -> float:  # type: ignore[no-untyped-def]
    return (f(s + h) - f(s - h)) / (2 * h)


def _path(name: str):  # type: ignore[no-untyped-def]
    """Built inside each test: a path built at collection time would keep the unmutated code's state."""
    return {"line": lambda: LinePath(0.2, -0.1, 0.6, 0.25, length=2.0),
            "circle-ccw": lambda: CirclePath(0.5, -0.3, 1.2, 0.2, start_angle=0.3, ccw=True, duration=20.0),
            "circle-cw": lambda: CirclePath(-0.5, 0.3, 0.7, 0.3, start_angle=-1.0, ccw=False),
            "waypoints": lambda: WaypointPath(((0.0, 0.0), (1.0, 0.3), (1.6, 1.1), (0.4, 1.5), (-0.2, 0.9)),
                                              0.25)}[name]()


@pytest.mark.parametrize("name", ["line", "circle-ccw", "circle-cw", "waypoints"])
def test_each_path_sample_is_consistent_with_its_own_derivatives(name: str) -> None:
    path = _path(name)
    end = path.duration if math.isfinite(path.duration) else 30.0
    for s in np.linspace(0.05, end - 0.05, 23).tolist():
        p = path.sample(s)
        assert p.dx == pytest.approx(_derivative(lambda v: path.sample(v).x, s), abs=1e-6)
        assert p.dy == pytest.approx(_derivative(lambda v: path.sample(v).y, s), abs=1e-6)
        assert p.ddx == pytest.approx(_derivative(lambda v: path.sample(v).dx, s), abs=1e-5)
        assert p.ddy == pytest.approx(_derivative(lambda v: path.sample(v).dy, s), abs=1e-5)
        assert p.psi == pytest.approx(math.atan2(p.dy, p.dx), abs=1e-12)
        heading = _derivative(lambda v: math.atan2(path.sample(v).dy, path.sample(v).dx), s)
        assert p.psi_rate == pytest.approx(heading, abs=1e-5)
        assert p.psi_acc == pytest.approx(_derivative(lambda v: path.sample(v).psi_rate, s), abs=1e-4)
        speed = math.hypot(p.dx, p.dy)
        if isinstance(path, LinePath | CirclePath):
            assert speed == pytest.approx(path.speed, rel=1e-12)
    start = path.sample(0.0)
    if isinstance(path, LinePath):
        assert (start.x, start.y) == (0.2, -0.1)
        end_p = path.sample(path.duration + 3.0)
        assert (end_p.x, end_p.y) == pytest.approx((0.2 + 2.0 * math.cos(0.6), -0.1 + 2.0 * math.sin(0.6)))
        assert (end_p.dx, end_p.dy, end_p.psi, end_p.psi_rate) == (0.0, 0.0, 0.6, 0.0)
        assert path.sample(-1.0).x == 0.2
    elif isinstance(path, CirclePath):
        assert math.hypot(start.x - path.cx, start.y - path.cy) == pytest.approx(path.radius)
        assert math.atan2(start.y - path.cy, start.x - path.cx) == pytest.approx(path.start_angle)
        assert start.psi_rate == pytest.approx((1 if path.ccw else -1) * path.speed / path.radius)
        assert path.sample(-2.0).x == start.x
        if math.isfinite(path.duration):
            stop = path.sample(path.duration + 1.0)
            last = path.sample(path.duration)
            assert (stop.x, stop.y, stop.dx, stop.dy, stop.psi_rate) == (last.x, last.y, 0.0, 0.0, 0.0)
            assert stop.psi == pytest.approx(last.psi)
    else:
        assert (start.x, start.y) == (0.0, 0.0)
        stop = path.sample(path.duration + 1.0)
        assert (stop.x, stop.y, stop.dx, stop.dy, stop.psi_rate) == (-0.2, 0.9, 0.0, 0.0, 0.0)
        pts, times = path.points, path.times
        for k, (x, y) in enumerate(pts[:-1]):  # the curve passes every waypoint at its time, with the
            q = path.sample(times[k])  # Catmull-Rom tangent there (one-sided at the ends)
            assert (q.x, q.y) == pytest.approx((x, y), abs=1e-12)
            a, b = max(k - 1, 0), min(k + 1, len(pts) - 1)
            span = times[b] - times[a]
            tangent = ((pts[b][0] - pts[a][0]) / span, (pts[b][1] - pts[a][1]) / span)
            assert (q.dx, q.dy) == pytest.approx(tangent, rel=1e-9)
        assert path.sample(-1.0).x == 0.0


def test_the_trajectory_config_builds_the_named_path_and_refuses_bad_values() -> None:
    line = TrajectoryConfig(kind="line", speed=0.3, x0=1.0, y0=2.0, heading=0.5, length=3.0).build()
    assert line.duration == pytest.approx(10.0) and line.sample(0.0).x == 1.0 and line.sample(0.0).y == 2.0
    circle = TrajectoryConfig(kind="circle", radius=2.0, speed=0.5, ccw=False, duration=7.0).build()
    assert circle.duration == 7.0 and circle.sample(1.0).psi_rate == pytest.approx(-0.25)
    wp = TrajectoryConfig(kind="waypoints", speed=0.5, waypoints=((0.0, 0.0), (3.0, 4.0))).build()
    assert wp.duration == pytest.approx(10.0)
    kinds = "must be line, circle or waypoints, got 'spiral'"
    for bad, key, detail in ((dict(kind="spiral"), "trajectory.kind", kinds),
                             (dict(speed=0.0), "trajectory.speed", "must be > 0"),
                             (dict(radius=0.0), "trajectory.radius", "must be > 0"),
                             (dict(length=0.0), "trajectory.length", "must be > 0"),
                             (dict(kind="waypoints", waypoints=((0.0, 0.0),)), "trajectory.waypoints",
                              "needs at least two points")):
        with pytest.raises(ConfigError) as err:
            TrajectoryConfig(**bad)  # type: ignore[arg-type]
        assert err.value.key == key and str(err.value).partition(": ")[2] == detail
    clock = PathClock(1.0)
    assert clock.advance(0.1, 0.25) == pytest.approx(1.075) and clock.rate == 0.75
    assert clock.advance(0.1, 1.5) == pytest.approx(1.075) and clock.rate == 0.0
    assert clock.advance(0.1, -0.5) == pytest.approx(1.175) and clock.rate == 1.0


def test_formation_slots_and_offsets() -> None:
    cfg = FormationConfig(radius=0.5)
    assert cfg.slots(1) == ((0.0, 0.0),)
    four = cfg.slots(4)
    assert four[0] == (0.5, 0.0) and four[1] == pytest.approx((0.0, 0.5))
    assert four[2] == pytest.approx((-0.5, 0.0))
    plans = FormationConfig(plans=(((0.0, 0.0),), ((0.1, 0.0), (-0.1, 0.0))))
    assert plans.slots(2) == ((0.1, 0.0), (-0.1, 0.0)) and plans.slots(1) == ((0.0, 0.0),)
    assert len(plans.slots(3)) == 3
    assert assign_offset(plans, [7, 3], 7) == (-0.1, 0.0) and assign_offset(plans, [7, 3], 3) == (0.1, 0.0)
    for bad, key, detail in ((dict(plans=(((0.0, 0.0),), ((0.0, 0.0),))), "formation.plans[1]",
                              "must hold 2 slots, has 1"),
                             (dict(radius=-0.1), "formation.radius", "must be >= 0"),
                             (dict(transition_time=-1.0), "formation.transition_time", "must be >= 0")):
        with pytest.raises(ConfigError) as err:
            FormationConfig(**bad)  # type: ignore[arg-type]
        assert err.value.key == key and str(err.value).partition(": ")[2] == detail


def _integrate(w0: np.ndarray, force: np.ndarray, damp: np.ndarray, mass: np.ndarray, dt: float,
               steps: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """M̄ η̇ = f − diag(D) η per robot row by RK4 (force, damping (B, 2); M̄ (2, 2)): (mean, end)."""
    m_inv = np.linalg.inv(mass)
    h = dt / steps

    def rate(w: np.ndarray) -> np.ndarray:
        return (force - damp * w) @ m_inv.T

    w = w0.copy()
    acc = np.zeros_like(w)
    for _ in range(steps):
        k1 = rate(w)
        k2 = rate(w + 0.5 * h * k1)
        k3 = rate(w + 0.5 * h * k2)
        k4 = rate(w + h * k3)
        nxt = w + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        acc += 0.5 * h * (w + nxt)
        w = nxt
    return acc / dt, w


def test_the_healthy_twin_and_the_per_wheel_twin_solve_their_equations_over_a_tick() -> None:
    from host.control.motor_model import HealthyMotorTwin, PerWheelMotorTwin

    motor = MotorModelConfig()
    dyn = WheelDynamics.from_config(RobotModelConfig())
    mass = np.array([[dyn.m11, dyn.m12], [dyn.m12, dyn.m11]])
    w0 = np.array([[2.0, 1.0], [-3.0, 4.0], [5.0, -0.5]])
    duty = np.array([[0.6, 0.3], [-0.5, 0.9], [1.4, -0.2]])  # 1.4: clipped to 1
    dt = 0.02
    twin = HealthyMotorTwin(3, motor, dyn)
    mean, end = twin.step(w0, duty, dt)
    force = motor.drive_gain * duty.clip(-1, 1) - motor.tau_coulomb * np.sign(w0)
    want_mean, want_end = _integrate(w0, force, np.full((3, 2), motor.damping), mass, dt)
    assert mean == pytest.approx(want_mean, rel=1e-6) and end == pytest.approx(want_end, rel=1e-6)
    # the drive-induced part: from wd0 under the drive alone (no friction); battery voltage scales it
    supply = np.array([5.0, 6.0, 7.0])
    _, _, dmean, dend = twin.step_parts(w0, 0.5 * w0, duty, dt, supply)
    drive = (motor.k_t / motor.r_a) * supply[:, None] * duty.clip(-1, 1)
    want_dmean, want_dend = _integrate(0.5 * w0, drive, np.full((3, 2), motor.damping), mass, dt)
    assert dmean == pytest.approx(want_dmean, rel=1e-6) and dend == pytest.approx(want_dend, rel=1e-6)
    # a second dt (the factor cache refreshed) and advance() keeps the end speed
    twin.omega[:] = w0
    m2, e2 = twin.advance(duty, 0.013)
    want2 = _integrate(w0, force, np.full((3, 2), motor.damping), mass, 0.013)
    assert m2 == pytest.approx(want2[0], rel=1e-6) and e2 == pytest.approx(want2[1], rel=1e-6)
    assert np.array_equal(twin.omega, e2)
    twin.reset(1, (0.5, -0.5))
    assert twin.omega[1].tolist() == [0.5, -0.5]
    # at rest under a drive below static friction: no force; above it: friction opposes the drive
    rest = np.zeros((1, 2))
    m_s, e_s = twin.step(rest, np.array([[0.5 * motor.tau_coulomb / motor.drive_gain, 0.5]]), dt)
    assert m_s[0, 0] != 0.0 or e_s[0, 0] != 0.0  # the coupling from the other wheel moves it...
    solo, _ = twin.step(rest, np.array([[0.5 * motor.tau_coulomb / motor.drive_gain, 0.0]]), dt)
    assert solo.tolist() == [[0.0, 0.0]]  # ...but on its own it does not break away
    # a wheel crossing zero with a drive that cannot beat friction stops at zero
    weak = -0.5 * motor.tau_coulomb / motor.drive_gain
    _, e_x = twin.step(np.array([[0.001, 0.0]]), np.array([[weak, 0.0]]), 0.5)
    assert e_x[0, 0] == 0.0
    # the speed clip
    fast = np.full((1, 2), motor.omega_max * 0.999)
    _, e_c = twin.step(fast, np.ones((1, 2)) * 1.0, 1.0)
    assert np.all(e_c <= motor.omega_max)

    odd = WheelParams(WheelMotor(0.12, 0.02, 0.0015, 6.0), WheelMotor(0.12, 0.002, 0.004, 6.0))
    wheels = [_wheels(), None, odd]
    per = PerWheelMotorTwin(3, motor, dyn, wheels)
    pm, pe = per.step(w0, duty, dt, supply)
    rows = [(w.right, w.left) if w is not None else None for w in wheels]
    gain = np.array([[r[0].drive_gain / r[0].v_ref, r[1].drive_gain / r[1].v_ref] if r else
                     [motor.drive_gain / motor.v_supply] * 2 for r in rows])
    damp = np.array([[r[0].damping, r[1].damping] if r else [motor.damping] * 2 for r in rows])
    tc = np.array([[r[0].tau_coulomb, r[1].tau_coulomb] if r else [motor.tau_coulomb] * 2 for r in rows])
    pforce = gain * supply[:, None] * duty.clip(-1, 1) - tc * np.sign(w0)
    want_pm, want_pe = _integrate(w0, pforce, damp, mass, dt)
    assert pm == pytest.approx(want_pm, rel=1e-6) and pe == pytest.approx(want_pe, rel=1e-6)
    _, _, pdm, pde = per.step_parts(w0, 0.5 * w0, duty, dt)
    pdrive = gain * motor.v_supply * duty.clip(-1, 1)
    want_pdm, want_pde = _integrate(0.5 * w0, pdrive, damp, mass, dt)
    assert pdm == pytest.approx(want_pdm, rel=1e-6) and pde == pytest.approx(want_pde, rel=1e-6)
    # the nominal row equals the plain twin's answer
    plain_m, plain_e = HealthyMotorTwin(3, motor, dyn).step(w0, duty, dt, supply)
    assert pm[1] == pytest.approx(plain_m[1], rel=1e-9) and pe[1] == pytest.approx(plain_e[1], rel=1e-9)
    sizes = []
    for k in range(20):  # many tick lengths: the block cache holds at most 17, then starts afresh
        per.step(w0, duty, 0.011 + 0.001 * k)
        sizes.append(len(per._blocks))
    assert max(sizes) == 17 and sizes[sizes.index(17) + 1] == 1
    again_m, again_e = per.step(w0, duty, dt, supply)
    assert np.array_equal(again_m, pm) and np.array_equal(again_e, pe)
    with pytest.raises(ValueError, match="2 WheelParams for 3 robots"):
        PerWheelMotorTwin(3, motor, dyn, [None, None])
