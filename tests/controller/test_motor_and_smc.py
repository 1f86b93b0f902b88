"""Inverse motor model, healthy-motor twin, and the distributed SMC on a ring of 4 robots."""

from __future__ import annotations

import math

import numpy as np
import pytest

from host.control.config import MotorModelConfig, RobotModelConfig, SmcConfig
from host.control.dynamics import WheelDynamics
from host.control.motor_model import HealthyMotorTwin, duty_for_torque, quantise_duty
from host.control.smc import DistributedSmc
from host.team.graph import GraphConfig, TeamGraph
from sim_robot.physics import MotorParams, RobotParams, RobotState, motor_torque, step_robot

MOTOR = MotorModelConfig()
SIM_MOTOR = MotorParams()


def test_host_motor_defaults_equal_the_emulator_defaults() -> None:
    for name in ("v_supply", "k_e", "k_t", "r_a", "b_viscous", "tau_coulomb", "tau_max", "omega_max"):
        assert getattr(MOTOR, name) == getattr(SIM_MOTOR, name), name
    dyn = WheelDynamics.from_config(RobotModelConfig())
    np.testing.assert_allclose([[dyn.m11, dyn.m12], [dyn.m12, dyn.m11]], RobotParams().mass_matrix())


@pytest.mark.parametrize("omega", [-6.0, -0.5, 0.7, 4.0, 9.0])
@pytest.mark.parametrize("tau", [-0.05, 0.0, 0.02, 0.08])
@pytest.mark.parametrize("theta", [1.0, 0.6])
def test_duty_for_torque_inverts_the_emulator_motor(omega: float, tau: float, theta: float) -> None:
    duty = duty_for_torque(tau, omega, MOTOR, theta)
    if abs(duty) < 1.0:
        assert motor_torque(duty, omega, theta, SIM_MOTOR) == pytest.approx(tau, abs=1e-12)


def test_quantise_duty_range() -> None:
    assert quantise_duty(1.7) == 255 and quantise_duty(-3) == -255 and quantise_duty(0.5) == 128
    assert quantise_duty(-0.0019) == 0


def test_twin_tracks_a_healthy_emulated_robot() -> None:
    params = RobotParams()
    twin = HealthyMotorTwin(1, MOTOR, WheelDynamics.from_config(RobotModelConfig()))
    state = RobotState(0.0, 0.0, 0.0, 0.0, 0.0)
    worst_mean = worst_end = 0.0
    for k in range(300):  # step changes of duty and a turn
        duty = np.array([[0.6, 0.6]] if k < 100 else [[0.8, 0.4]] if k < 200 else [[-0.3, 0.5]])
        a0 = (state.wheel_angle_r, state.wheel_angle_l)
        state = step_robot(state, float(duty[0, 0]), float(duty[0, 1]), params, 0.01)
        mean_true = ((state.wheel_angle_r - a0[0]) / 0.01, (state.wheel_angle_l - a0[1]) / 0.01)
        mean, end = twin.advance(duty, 0.01)
        worst_mean = max(worst_mean, abs(mean[0, 0] - mean_true[0]), abs(mean[0, 1] - mean_true[1]))
        worst_end = max(worst_end, abs(end[0, 0] - state.omega_r), abs(end[0, 1] - state.omega_l))
    assert worst_mean < 0.15 and worst_end < 0.15  # rad/s, including zero crossings and the turn


def test_smc_converges_for_four_robots_on_a_ring() -> None:
    """Four robots' wheel dynamics (emulator physics) under the distributed SMC; each robot's γ uses
    only its two ring neighbours' errors from the previous tick."""
    cfg = SmcConfig(C=1.0, lam=5.0, beta=2.0, K=20.0, phi=0.5, tau_limit=0.15)
    dyn = WheelDynamics.from_config(RobotModelConfig())
    ids = [1, 2, 3, 4]
    graph = TeamGraph(ids, GraphConfig())
    assert graph.laplacian(ids) == [[2, -1, 0, -1], [-1, 2, -1, 0], [0, -1, 2, -1], [-1, 0, -1, 2]]
    params = RobotParams()
    smc = {r: DistributedSmc(cfg, dyn, MOTOR) for r in ids}
    state = {r: RobotState(0.0, 0.0, 0.0, 2.0 * r - 4.0, 1.0 * r) for r in ids}  # different starts
    errors = dict.fromkeys(ids, (0.0, 0.0))
    history = []
    for k in range(500):
        t = k * 0.01
        ref = (6.0 + 0.5 * math.sin(t), 5.0 - 0.5 * math.sin(t))  # a slowly varying common setpoint
        new_errors = {}
        for r in ids:
            eta = (state[r].omega_r, state[r].omega_l)
            e = (eta[0] - ref[0], eta[1] - ref[1])
            g = [sum(a * (e[m] - errors[j][m]) for j, a in graph.neighbours(r, ids).items()) for m in (0, 1)]
            out = smc[r].step(eta, ref, e, (g[0], g[1]), (1.0, 1.0), 0.01)
            new_errors[r] = e
            state[r] = step_robot(state[r], out.duty[0], out.duty[1], params, 0.01)
        errors = new_errors
        history.append(max(max(abs(v) for v in e) for e in errors.values()))
    assert history[0] > 3.0
    assert max(history[-100:]) < 2e-3  # rad/s, tracking the moving setpoint after 4 s (about 3e-4)
    spread = max(abs(errors[i][m] - errors[j][m]) for i in ids for j in ids for m in (0, 1))
    assert spread < 2e-3
