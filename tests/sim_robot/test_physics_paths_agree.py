"""sim_robot.physics: its three integrators agree on every branch of the model (issue 20).

The emulator steps robots through the compiled kernel (``integrate``); ``integrate_python`` is the
same substep loop in Python (what runs where no C compiler is), and ``step_robot_reference`` the
naive statement of the model (docs/model.md).  A bug planted in any one of them must show as a
disagreement, so each case below drives one branch: forward, backward and standing wheels, the
static-friction band and a wheel crossing zero in it, torque saturation both ways, the speed
clamp both ways, duty and θ clipping, unequal wheel motors, the steady fast path, substep counts
that are and are not whole.  The mutation run of the module left most of the Python loop and
the reference unexercised (the suite only ran the compiled kernel).
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from sim_robot import kernel, physics
from sim_robot.errors import ParameterError
from sim_robot.physics import (
    MotorParams,
    RobotParams,
    RobotState,
    body_velocity,
    duty_for_speed,
    integrate,
    integrate_python,
    motor_torque,
    state_from_tuple,
    state_tuple,
    steady_state_speed,
    step_robot,
    step_robot_reference,
    wheel_accelerations,
    with_pose,
    wrap_angle,
)

P = RobotParams()
M = P.motor
#: unequal wheels: the right one has more friction, the left one a weaker, faster motor
UNEQUAL = RobotParams(motor_right=MotorParams(b_viscous=2.0e-4, tau_coulomb=3.0e-3),
                      motor_left=MotorParams(k_e=0.45, k_t=0.45, r_a=18.0, b_viscous=0.5e-4,
                                             tau_coulomb=1.5e-3))
NO_OFFSET = RobotParams(d=0.0)  # the centre of mass on the axle: no Coriolis coupling
SMALL = 0.5 * M.tau_coulomb / M.drive_gain  # a duty inside the static-friction band

#: (name, params, state (x, y, phi, ω_R, ω_L, angle_R, angle_L), duty_r, duty_l, θ_r, θ_l, dt)
CASES = [
    ("forward, turning", P, (0.1, 0.2, 0.3, 2.0, 1.0, 0.0, 0.0), 0.9, 0.4, 1.0, 1.0, 0.01),
    ("backward both", P, (0.0, 0.0, -2.5, -3.0, -1.0, 1.0, 2.0), -0.8, -0.3, 1.0, 1.0, 0.01),
    ("spin from rest", P, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 1.0, -1.0, 1.0, 1.0, 0.02),
    ("standing wheels hold in the band", P, (1.0, -1.0, 1.0, 0.0, 0.0, 0.0, 0.0),
     SMALL, -SMALL, 1.0, 1.0, 0.05),
    ("crossing zero in the band stops", P, (0.0, 0.0, 0.0, 0.05, -0.05, 0.0, 0.0),
     SMALL, -SMALL, 1.0, 1.0, 0.05),
    ("reversing at speed saturates", NO_OFFSET, (0.0, 0.0, 0.0, 10.0, -10.0, 0.0, 0.0),
     -1.0, 1.0, 1.0, 1.0, 0.01),
    ("clipped duties and thetas", P, (0.0, 0.0, 0.5, 1.0, 1.0, 0.0, 0.0), 1.7, -2.0, 2.5, -0.5, 0.01),
    ("a partial fault on the right", P, (0.0, 0.0, 0.0, 5.0, 5.0, 0.0, 0.0), 0.6, 0.6, 0.4, 1.0, 0.013),
    ("unequal motors", UNEQUAL, (0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0), 0.5, 0.5, 1.0, 1.0, 0.01),
    ("unequal motors backward", UNEQUAL, (0.0, 0.0, 0.0, -1.0, -1.0, 0.0, 0.0), -0.5, -0.5, 1.0, 1.0, 0.01),
    ("unequal motors in the right band only", UNEQUAL, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
     0.9 * 3.0e-3 / M.drive_gain, 0.9 * 3.0e-3 / M.drive_gain, 1.0, 1.0, 0.03),
    ("a part of a substep", P, (0.0, 0.0, 0.0, 1.0, 2.0, 0.0, 0.0), 0.3, 0.7, 1.0, 1.0, 0.0004),
    ("not a whole number of substeps", P, (0.0, 0.0, 3.1, 4.0, 4.5, 0.0, 0.0), 0.5, 0.2, 1.0, 0.8, 0.0037),
    ("a long segment", P, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 0.7, 0.2, 1.0, 1.0, 0.25),
    # the band is judged on the clipped duty and θ: over-range inputs that clip into the band
    ("a clipped duty with a weak wheel crosses zero", P, (0.0, 0.0, 0.0, 0.001, -0.001, 0.0, 0.0),
     -1.7, 1.7, 0.01, 0.01, 0.01),
    ("a partial fault puts the drive into the band", P, (0.0, 0.0, 0.0, 0.001, -0.001, 0.0, 0.0),
     -0.02, 0.02, 0.5, 0.5, 0.01),
    # a standing wheel in its band, pushed off zero by the other wheel's coupling (not a crossing)
    ("a standing wheel pushed backward by the coupling", P, (0.0, 0.0, 0.0, 0.0, 5.0, 0.0, 0.0),
     SMALL, -0.8, 1.0, 1.0, 0.01),
]


def _speed_clamp_state(params: RobotParams, sign: float) -> tuple[float, ...]:
    w = sign * params.motor.omega_max
    return (0.0, 0.0, 0.0, w, w, 0.0, 0.0)


STRONG = RobotParams(motor=MotorParams(v_supply=12.0))  # twice the voltage: the speed clamp takes over
CASES += [
    ("at the speed clamp forward", STRONG, _speed_clamp_state(STRONG, 1.0), 1.0, 1.0, 1.0, 1.0, 0.01),
    ("at the speed clamp backward", STRONG, _speed_clamp_state(STRONG, -1.0), -1.0, -1.0, 1.0, 1.0, 0.01),
    ("reaching the speed clamp", STRONG, (0.0, 0.0, 0.0, 9.0, -9.0, 0.0, 0.0), 1.0, -1.0, 1.0, 1.0, 0.2),
]
CASE_IDS = [c[0] for c in CASES]


@pytest.mark.parametrize(("name", "params", "start", "duty_r", "duty_l", "theta_r", "theta_l", "dt"),
                         CASES, ids=CASE_IDS)
def test_the_python_loop_matches_the_reference(name: str, params: RobotParams, start: tuple[float, ...],
                                               duty_r: float, duty_l: float, theta_r: float, theta_l: float,
                                               dt: float) -> None:
    params = replace(params)  # a new instance: its per-input drive cache starts empty
    py = state_from_tuple(integrate_python(start, duty_r, duty_l, theta_r, theta_l, params, dt))  # type: ignore[arg-type]
    ref = step_robot_reference(state_from_tuple(start), duty_r, duty_l, params, dt,  # type: ignore[arg-type]
                               theta_r=theta_r, theta_l=theta_l)
    for field in ("x", "y", "phi", "omega_r", "omega_l", "wheel_angle_r", "wheel_angle_l"):
        assert getattr(py, field) == pytest.approx(getattr(ref, field), rel=1e-9, abs=1e-12), field


@pytest.mark.parametrize(("name", "params", "start", "duty_r", "duty_l", "theta_r", "theta_l", "dt"),
                         CASES, ids=CASE_IDS)
def test_the_compiled_kernel_is_the_python_loop_bit_for_bit(
        name: str, params: RobotParams, start: tuple[float, ...], duty_r: float, duty_l: float,
        theta_r: float, theta_l: float, dt: float) -> None:
    params = replace(params)  # a new instance: its per-input drive cache starts empty
    py = integrate_python(start, duty_r, duty_l, theta_r, theta_l, params, dt)  # type: ignore[arg-type]
    fast = integrate(start, duty_r, duty_l, theta_r, theta_l, params, dt)  # type: ignore[arg-type]
    assert fast == py
    stepped = step_robot(state_from_tuple(start), duty_r, duty_l, params, dt,  # type: ignore[arg-type]
                         theta_r=theta_r, theta_l=theta_l)
    assert stepped == state_from_tuple(py)


def test_each_branch_does_what_the_model_says() -> None:
    """The reference's own answers for the cases above (so all three cannot share one bug)."""
    def ref(case: str) -> RobotState:
        _, params, start, dr, dl, tr, tl, dt = CASES[CASE_IDS.index(case)]
        return step_robot_reference(state_from_tuple(start), dr, dl, params, dt,  # type: ignore[arg-type]
                                    theta_r=tr, theta_l=tl)

    hold = ref("standing wheels hold in the band")
    assert (hold.x, hold.y, hold.phi, hold.omega_r, hold.omega_l) == (1.0, -1.0, 1.0, 0.0, 0.0)
    stop = ref("crossing zero in the band stops")
    assert stop.omega_r == 0.0 and stop.omega_l == 0.0
    fwd, back = ref("at the speed clamp forward"), ref("at the speed clamp backward")
    assert fwd.omega_r == fwd.omega_l == STRONG.motor.omega_max
    assert back.omega_r == back.omega_l == -STRONG.motor.omega_max
    reach = ref("reaching the speed clamp")
    assert reach.omega_r == STRONG.motor.omega_max and reach.omega_l == -STRONG.motor.omega_max
    # duties clip to ±1 and θ to [0, THETA_MAX = 2]: 1.7 -> 1 with θ 2.5 -> 2; -2 -> -1 with θ -0.5 -> 0
    _, _, start, *_ = CASES[CASE_IDS.index("clipped duties and thetas")]
    clipped = step_robot_reference(state_from_tuple(start), 1.0, -1.0, P, 0.01,  # type: ignore[arg-type]
                                   theta_r=2.0, theta_l=0.0)
    assert ref("clipped duties and thetas") == clipped
    # a partial fault: the right wheel is slower than the left under the same duty
    part = ref("a partial fault on the right")
    assert part.omega_r < part.omega_l and part.phi < 0.0
    # reversing a spin at speed: both wheels decelerate at the torque limit, the same magnitude
    # (no Coriolis coupling with the centre of mass on the axle)
    rev = ref("reversing at speed saturates")
    assert rev.omega_r < 10.0 and rev.omega_l > -10.0
    assert 10.0 - rev.omega_r == pytest.approx(rev.omega_l + 10.0, rel=1e-12)
    # the right wheel's band holds it, the left one's does not
    band = ref("unequal motors in the right band only")
    assert band.omega_r == 0.0 and band.omega_l > 0.0


def test_wheel_angles_and_pose_integrate_the_speeds() -> None:
    # a steady straight run at the free speed: the pose and both wheel angles grow by ω·t
    w = steady_state_speed(0.5, M)
    start = RobotState(0.0, 0.0, 0.0, w, w, 1.0, -1.0)
    for step in (step_robot, step_robot_reference):
        end = step(start, 0.5, 0.5, P, 0.5)
        assert end.omega_r == pytest.approx(w, rel=1e-9) and end.omega_l == pytest.approx(w, rel=1e-9)
        assert end.x == pytest.approx(P.r * w * 0.5, rel=1e-9)
        assert end.y == pytest.approx(0.0, abs=1e-12) and end.phi == pytest.approx(0.0, abs=1e-12)
        assert end.wheel_angle_r == pytest.approx(1.0 + w * 0.5, rel=1e-9)
        assert end.wheel_angle_l == pytest.approx(-1.0 + w * 0.5, rel=1e-9)
    # heading π/2: the robot moves along +y
    up = step_robot(RobotState(0.0, 0.0, math.pi / 2, w, w), 0.5, 0.5, P, 0.5)
    assert up.y == pytest.approx(P.r * w * 0.5, rel=1e-9) and abs(up.x) < 1e-12


def test_wheel_accelerations_are_the_first_substeps_change() -> None:
    state = RobotState(0.0, 0.0, 0.0, 2.0, -1.5)
    h = 1e-4
    for params, theta in ((P, 1.0), (UNEQUAL, 0.6)):
        acc_r, acc_l = wheel_accelerations(state, 0.8, -0.3, params, theta_r=theta, theta_l=1.0)
        nxt = step_robot_reference(state, 0.8, -0.3, params, h, theta_r=theta, theta_l=1.0)
        assert acc_r == pytest.approx((nxt.omega_r - state.omega_r) / h, rel=1e-9)
        assert acc_l == pytest.approx((nxt.omega_l - state.omega_l) / h, rel=1e-9)
    # from rest with equal duties the wheels accelerate equally, at the drive torque over M̄ row sums
    a_r, a_l = wheel_accelerations(RobotState(0, 0, 0, 0, 0), 1.0, 1.0, P)
    m11, m12 = P.mass_matrix()[0]
    assert a_r == a_l == pytest.approx((M.drive_gain - M.tau_coulomb) / (m11 + m12), rel=1e-12)


def test_motor_torque_follows_the_model_on_each_branch() -> None:
    w = 3.0
    drive = M.drive_gain * 0.6 * 0.5
    assert motor_torque(0.5, w, 0.6, M) == pytest.approx(drive - M.damping * w - M.tau_coulomb, rel=1e-12)
    assert motor_torque(0.5, -w, 0.6, M) == pytest.approx(drive + M.damping * w + M.tau_coulomb, rel=1e-12)
    # at rest: static friction takes up to tau_coulomb of the drive, both signs
    assert motor_torque(0.5, 0.0, 1.0, M) == pytest.approx(M.drive_gain * 0.5 - M.tau_coulomb, rel=1e-12)
    assert motor_torque(-0.5, 0.0, 1.0, M) == pytest.approx(-M.drive_gain * 0.5 + M.tau_coulomb, rel=1e-12)
    # θ and duty clip (a weak θ keeps the torque under its limit, so the clip shows)
    assert motor_torque(3.0, 0.0, 5.0, M) == motor_torque(1.0, 0.0, 2.0, M)
    assert motor_torque(-3.0, 0.0, -1.0, M) == 0.0
    assert motor_torque(1.5, 0.0, 0.2, M) == motor_torque(1.0, 0.0, 0.2, M) != 0.0
    assert motor_torque(-1.5, 0.0, 0.2, M) == motor_torque(-1.0, 0.0, 0.2, M) != 0.0
    # at the speed limit: no drive beyond it, but braking still acts
    strong = MotorParams(v_supply=12.0)
    assert motor_torque(1.0, strong.omega_max, 1.0, strong) == 0.0
    assert motor_torque(-1.0, -strong.omega_max, 1.0, strong) == 0.0
    assert motor_torque(-1.0, strong.omega_max, 1.0, strong) == -strong.tau_max
    assert motor_torque(1.0, -strong.omega_max, 1.0, strong) == strong.tau_max


def test_body_velocity_is_the_kinematics() -> None:
    v, phi_dot = body_velocity(RobotState(0, 0, 0, 3.0, 1.0), P)
    assert v == pytest.approx(P.r / 2 * 4.0, rel=1e-15)
    assert phi_dot == pytest.approx(P.r / (2 * P.L) * 2.0, rel=1e-15)


def test_from_ratings_reproduces_the_default_motor_and_a_custom_one() -> None:
    default = MotorParams.from_ratings()
    for name in ("v_supply", "k_e", "k_t", "r_a", "b_viscous", "tau_coulomb", "tau_max", "omega_max"):
        assert getattr(default, name) == pytest.approx(getattr(M, name), rel=2e-4), name
    fast = MotorParams.from_ratings(no_load_speed=20.0, stall_torque=0.3, v_supply=12.0, b_viscous=2e-4,
                                    tau_coulomb=1e-3)
    assert fast.drive_gain == pytest.approx(0.3, rel=1e-12)  # the stall torque per unit duty
    assert (fast.tau_max, fast.omega_max, fast.v_supply) == (0.3, 20.0, 12.0)
    assert (fast.b_viscous, fast.tau_coulomb) == (2e-4, 1e-3)
    assert fast.k_e == fast.k_t
    # the free wheel at full duty settles at the rated no-load speed
    drive_free = fast.drive_gain - fast.tau_coulomb
    assert drive_free / fast.damping == pytest.approx(20.0, rel=1e-12)
    limits = MotorParams.from_ratings(tau_max=0.1, omega_max=9.0)
    assert (limits.tau_max, limits.omega_max) == (0.1, 9.0)
    with pytest.raises(ParameterError,
                       match=r"^motor ratings: friction exceeds the stall torque, no solution for k_e$"):
        MotorParams.from_ratings(stall_torque=0.001)
    for name in ("no_load_speed", "stall_torque", "v_supply"):
        with pytest.raises(ParameterError, match=rf"^motor\.{name} must be a finite number > 0, got 0\.0$"):
            MotorParams.from_ratings(**{name: 0.0})


@pytest.mark.parametrize("name", ["v_supply", "k_e", "k_t", "r_a", "tau_max", "omega_max"])
def test_every_motor_constant_must_be_positive(name: str) -> None:
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ParameterError, match=rf"motor\.{name} must be a finite number > 0"):
            MotorParams(**{name: bad})


@pytest.mark.parametrize("name", ["b_viscous", "tau_coulomb"])
def test_friction_may_be_zero_but_not_negative(name: str) -> None:
    assert getattr(MotorParams(**{name: 0.0}), name) == 0.0
    with pytest.raises(ParameterError, match=rf"motor\.{name} must be a finite number >= 0"):
        MotorParams(**{name: -1e-6})


@pytest.mark.parametrize("name", ["r", "L", "m_c", "m_w", "I_c", "I_w"])
def test_every_robot_dimension_must_be_positive(name: str) -> None:
    with pytest.raises(ParameterError, match=rf"robot\.{name} must be a finite number > 0"):
        RobotParams(**{name: 0.0})


def test_the_offset_and_diameter_inertia_may_be_zero() -> None:
    assert RobotParams(d=0.0, I_m=0.0).d == 0.0
    for name in ("d", "I_m"):
        refusal = rf"^robot\.{name} must be a finite number >= 0, got -0\.01$"
        with pytest.raises(ParameterError, match=refusal):
            RobotParams(**{name: -0.01})
    with pytest.raises(ParameterError, match=r"^robot\.motor must be a MotorParams, got float$"):
        RobotParams(motor=0.5)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match=r"^robot\.motor_left must be a MotorParams or None, got str$"):
        RobotParams(motor_left="strong")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match=r"set them in motor$"):
        RobotParams(motor_left=MotorParams(tau_max=0.2))


def test_bad_time_steps_are_refused_everywhere() -> None:
    rest = RobotState(0.0, 0.0, 0.0, 0.0, 0.0)
    for bad in (-0.01, math.nan, math.inf):
        for fn in (step_robot, step_robot_reference):
            with pytest.raises(ParameterError, match="dt must be a finite number >= 0"):
                fn(rest, 0.1, 0.1, P, bad)
        with pytest.raises(ParameterError, match="dt must be a finite number >= 0"):
            integrate_python(state_tuple(rest), 0.1, 0.1, 1.0, 1.0, P, bad)
    for bad_sub in (0.0, -1e-3, 1.5e-3):
        with pytest.raises(ParameterError, match="max_substep must lie in"):
            step_robot_reference(rest, 0.1, 0.1, P, 0.01, max_substep=bad_sub)
        with pytest.raises(ParameterError, match="max_substep must lie in"):
            integrate(state_tuple(rest), 0.1, 0.1, 1.0, 1.0, P, 0.01, bad_sub)
    # dt 0: nothing moves, not even a wheel over the speed limit (and the substep is still checked)
    moving = RobotState(1.0, 2.0, 0.5, 30.0, -40.0, 5.0, 6.0)
    assert step_robot_reference(moving, 1.0, 1.0, P, 0.0) == moving
    assert integrate_python(state_tuple(moving), 1.0, 1.0, 1.0, 1.0, P, 0.0) == state_tuple(moving)
    with pytest.raises(ParameterError, match="max_substep"):
        step_robot(moving, 1.0, 1.0, P, 0.0, max_substep=0.0)


def test_a_one_second_step_moves_the_robot() -> None:
    end = step_robot_reference(RobotState(0.0, 0.0, 0.0, 0.0, 0.0), 0.5, 0.5, P, 1.0)
    assert end.x > 0.1 and end.omega_r > 1.0


@pytest.mark.skipif(kernel.load() is None, reason="no C compiler: the kernel cannot be built here")
def test_the_compiled_kernel_is_loaded_once_and_then_reused(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(physics, "_KERNEL", [])
    fn = physics._kernel_fn()
    assert fn is not None and [fn] == physics._KERNEL
    assert physics._kernel_fn() is fn


def test_a_smaller_substep_is_taken_as_given() -> None:
    start = (0.0, 0.0, 0.0, 1.0, 2.0, 0.0, 0.0)
    fine = integrate_python(start, 0.8, 0.1, 1.0, 1.0, P, 0.01, 2.5e-4)
    assert fine == integrate(start, 0.8, 0.1, 1.0, 1.0, P, 0.01, 2.5e-4)
    ref = step_robot_reference(state_from_tuple(start), 0.8, 0.1, P, 0.01, max_substep=2.5e-4)
    assert fine[3] == pytest.approx(ref.omega_r, rel=1e-9) and fine[0] == pytest.approx(ref.x, rel=1e-9)
    coarse = integrate_python(start, 0.8, 0.1, 1.0, 1.0, P, 0.01)
    assert fine != coarse  # 40 substeps, not 10


def test_angles_wrap_to_minus_pi_exclusive_pi_inclusive() -> None:
    assert wrap_angle(0.0) == 0.0
    assert wrap_angle(math.pi) == math.pi
    assert wrap_angle(-math.pi) == math.pi
    assert wrap_angle(0.1 + 2 * math.pi) == pytest.approx(0.1, abs=1e-12)
    assert wrap_angle(-0.1 - 4 * math.pi) == pytest.approx(-0.1, abs=1e-12)
    assert wrap_angle(math.pi + 0.2) == pytest.approx(-math.pi + 0.2, abs=1e-12)


def test_state_tuples_round_trip_and_wrap_the_heading() -> None:
    s = RobotState(1.0, 2.0, 0.5, 3.0, 4.0, 5.0, 6.0)
    assert state_tuple(s) == (1.0, 2.0, 0.5, 3.0, 4.0, 5.0, 6.0)
    assert state_from_tuple(state_tuple(s)) == s
    wrapped = state_from_tuple((1.0, 2.0, 0.5 + 2 * math.pi, 3.0, 4.0, 5.0, 6.0))
    assert wrapped.phi == pytest.approx(0.5, abs=1e-12) and wrapped.wheel_angle_l == 6.0


def test_with_pose_moves_the_robot_and_keeps_its_wheels() -> None:
    s = RobotState(1.0, 2.0, 0.5, 3.0, 4.0, 5.0, 6.0)
    moved = with_pose(s, -1.0, -2.0, 3 * math.pi)
    assert (moved.x, moved.y) == (-1.0, -2.0) and moved.phi == pytest.approx(math.pi)
    assert (moved.omega_r, moved.omega_l, moved.wheel_angle_r, moved.wheel_angle_l) == (3.0, 4.0, 5.0, 6.0)


def test_the_steady_state_helpers_clip_the_duty_to_one() -> None:
    weak = MotorParams(v_supply=3.0)  # full duty settles at ~5.2 rad/s, half the speed limit
    assert steady_state_speed(1.0, weak) < weak.omega_max / 2
    assert steady_state_speed(1.5, weak) == steady_state_speed(1.0, weak)
    assert steady_state_speed(-1.5, weak) == steady_state_speed(-1.0, weak)
    # its speed limit would need twice the full duty: clipped to exactly ±1
    assert duty_for_speed(weak.omega_max, weak) == 1.0 and duty_for_speed(-weak.omega_max, weak) == -1.0
