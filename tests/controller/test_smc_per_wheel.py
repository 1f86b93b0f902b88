"""The SMC's inverse motor model per calibrated wheel (docs/model.md §7, docs/bringup.md).

A robot in the calibration (TeamController(wheel_params=...)) has its duty computed from each of its
wheels' own drive gain, damping and Coulomb friction; a robot without one keeps the nominal model.
The three implementations (the per-agent reference host.control.smc, the numpy law
host.control.batch, the compiled law host.team.batch_kernel) must give the same floats, bit for bit,
over a closed-loop mission of a team in which some robots are calibrated and some are not.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from host.config import load_lab_config
from host.control.batch import SmcBank, wheel_table
from host.control.config import MotorModelConfig, SmcConfig
from host.control.dynamics import WheelDynamics
from host.control.motor_model import WheelMotor, WheelParams, duty_for_torque
from host.control.smc import DistributedSmc
from host.team import batch_kernel
from host.team.controller import Measurement, TeamController
from sim_robot.physics import MotorParams, RobotParams, RobotState, step_robot

DT = 0.01
DEMO = Path(__file__).resolve().parents[2] / "host" / "demo.yaml"
MOTOR = MotorModelConfig()


def _wheel(gain: float, damping: float, coulomb: float, v_ref: float = 6.0) -> WheelMotor:
    return WheelMotor(MOTOR.drive_gain * gain, MOTOR.damping * damping, MOTOR.tau_coulomb * coulomb, v_ref)


def test_a_calibrated_wheels_duty_gives_exactly_the_torque_asked_of_its_own_motor() -> None:
    w = _wheel(0.86, 1.2, 1.3, v_ref=6.3)
    for tau, omega, theta, supply in ((0.02, 4.0, 1.0, 6.1), (-0.01, -1.5, 0.6, 5.8), (0.01, 0.0, 1.0, None)):
        duty = duty_for_torque(tau, omega, MOTOR, theta, 1.0, supply, w)
        volts = MOTOR.v_supply if supply is None else supply
        sgn = math.copysign(1.0, omega) if omega else 1.0
        assert abs(duty) < 1.0  # not saturated
        got = w.drive_gain * volts / w.v_ref * theta * duty - w.damping * omega - w.tau_coulomb * sgn
        assert got == pytest.approx(tau, rel=1e-12, abs=1e-15)
        # ... and what the nominal model would have asked for is not that
        assert abs(duty_for_torque(tau, omega, MOTOR, theta, 1.0, supply) - duty) > 1e-3


def test_the_dead_zone_is_compensated_per_wheel() -> None:
    """At rest with zero torque asked the duty is the wheel's own breakaway duty c_w / g_w."""
    w = _wheel(0.9, 1.0, 1.5)
    dead = w.tau_coulomb / w.drive_gain
    assert duty_for_torque(0.0, 0.0, MOTOR, 1.0, 1.0, None, w) == pytest.approx(dead)
    assert duty_for_torque(0.0, 0.0, MOTOR, 1.0, -1.0, None, w) == pytest.approx(-dead)


def test_the_scalar_smc_uses_each_wheel_of_its_robot_and_the_numpy_bank_agrees() -> None:
    dyn = WheelDynamics.from_config(load_lab_config(DEMO).controller.robot)
    cfg = SmcConfig()
    wp = WheelParams(_wheel(1.12, 0.9, 1.1), _wheel(0.88, 1.15, 0.8, v_ref=6.2))
    args = ((3.0, 2.5), (3.3, 2.9), (-0.3, -0.4), (0.05, -0.02), (1.0, 0.7), DT, 5.9, None)
    nominal = DistributedSmc(cfg, dyn, MOTOR).step(*args)
    own = DistributedSmc(cfg, dyn, MOTOR, wp).step(*args)
    assert own.torque == nominal.torque  # the law is the same: only the inverse motor model differs
    for j, w in enumerate((wp.right, wp.left)):
        tau, omega, theta, hint = own.torque[j], args[0][j], args[4][j], args[1][j]
        assert own.duty[j] == duty_for_torque(tau, omega, MOTOR, theta, hint, 5.9, w)
        assert own.duty[j] != nominal.duty[j]
    # the numpy law: row 0 calibrated, row 1 nominal, the same floats as the scalar SMC
    bank = SmcBank(2, cfg, dyn, MOTOR, [wp, None])
    two = lambda a: np.array([a, a], dtype=float)  # noqa: E731
    out = bank.step(slice(None), two(args[0]), two(args[1]), two(args[2]), two(args[3]), two(args[4]), DT,
                    np.array([5.9, 5.9]), None)
    assert out.duty[0].tolist() == list(own.duty) and out.duty[1].tolist() == list(nominal.duty)


def test_a_nominal_wheel_table_holds_the_nominal_models_floats() -> None:
    t = wheel_table(3, MOTOR, [None, WheelParams(_wheel(1.1, 1.0, 1.0), _wheel(0.9, 1.0, 1.0)), None])
    assert t.shape == (3, 2, 4)
    for k in (0, 2):
        assert t[k].tolist() == [[MOTOR.k_t, MOTOR.r_a, MOTOR.damping, MOTOR.tau_coulomb]] * 2
    assert t[1, 0, 0] == MOTOR.drive_gain * 1.1 and t[1, 1, 1] == 6.0


def _team_wheels() -> dict[int, WheelParams]:
    """Robots 1 and 3 calibrated (±15 % gains, friction off nominal); 2 and 4 not."""
    return {1: WheelParams(_wheel(1.12, 1.2, 1.1), _wheel(0.90, 0.85, 1.3)),
            3: WheelParams(_wheel(1.00, 1.0, 1.0, v_ref=6.2), _wheel(1.15, 1.3, 0.9, v_ref=6.2))}


def _emulated(wp: WheelParams | None) -> RobotParams:
    """A robot whose wheels are the calibrated ones (the emulator's motor constants scaled to match)."""
    if wp is None:
        return RobotParams()
    m = MotorParams()

    def one(w: WheelMotor) -> MotorParams:
        k = w.drive_gain / MOTOR.drive_gain  # the torque constant scales the drive (and the back-EMF)
        b = max(w.damping - m.k_t * k * m.k_e / m.r_a, 1e-6)
        return replace(m, k_t=m.k_t * k, k_e=m.k_e, b_viscous=b, tau_coulomb=w.tau_coulomb)

    return RobotParams(motor_right=one(wp.right), motor_left=one(wp.left))


def _fly(kinds: list[str], ticks: int, monkeypatch: pytest.MonkeyPatch) -> list[list]:
    """The demo controller on robots 1..4 in closed loop with the emulator's physics, once per kind
    of agents (all fed the same measurements); returns each kind's commands per tick."""
    cfg = load_lab_config(DEMO).controller
    ids = [1, 2, 3, 4]
    wheels = _team_wheels()
    ctls = []
    for kind in kinds:
        if kind == "numpy":
            monkeypatch.setenv(batch_kernel.ENV, "numpy")
        ctl = TeamController(ids, cfg, agents="per-agent" if kind == "per-agent" else "batched",
                             wheel_params=wheels)
        monkeypatch.delenv(batch_kernel.ENV, raising=False)
        assert (ctl.batch.law if ctl.batch is not None else "per-agent") == kind
        ctls.append(ctl)
    ref = ctls[0]
    params = {r: _emulated(wheels.get(r)) for r in ids}
    rho = RobotParams().r / (2.0 * RobotParams().L)
    rng = np.random.default_rng(11)
    states = {}
    for r in ids:
        x, y, phi = ref.estimator.initial_pose[ref.index[r]]
        states[r] = RobotState(float(x), float(y), float(phi), 0.0, 0.0)
    sent = {r: [(0.0, 0.0), (0.0, 0.0)] for r in ids}
    log: list[list] = [[] for _ in kinds]
    for k in range(ticks):
        t = (k + 1) * DT
        z = rng.standard_normal((len(ids), 6))
        meas = {r: Measurement(st.x + 1e-3 * z[i, 0], st.y + 1e-3 * z[i, 1], st.phi + 2e-3 * z[i, 2],
                               st.omega_r + 0.05 * z[i, 3], st.omega_l + 0.05 * z[i, 4], t - DT,
                               battery_voltage=6.1, applied_duty=sent[r][0],
                               gyro_z=rho * (st.omega_r - st.omega_l) + 0.003 * z[i, 5], pose_stamp=t - DT)
                for i, (r, st) in enumerate(states.items())}
        cmds = [c.tick(meas, DT) for c in ctls]
        for i, c in enumerate(cmds):
            log[i].append(c)
        for r in ids:
            c = cmds[0][r]
            duty = (c.duty_right / 255, c.duty_left / 255) if c.enable else (0.0, 0.0)
            sent[r] = [sent[r][1], duty]
            states[r] = step_robot(states[r], duty[0], duty[1], params[r], DT, 1.0, 1.0)
    for i in range(1, len(ctls)):  # the statuses (torques, errors) too
        for r in ids:
            assert ref.diagnostics[r].status == ctls[i].diagnostics[r].status, kinds[i]
    return log


def test_per_agent_numpy_and_compiled_give_the_same_commands_with_a_partly_calibrated_team(
        monkeypatch: pytest.MonkeyPatch) -> None:
    if batch_kernel.load() is None:
        pytest.fail("the compiled control law did not build or failed its self check (is there a cc?)")
    ref, num, comp = _fly(["per-agent", "numpy", "compiled"], 800, monkeypatch)
    for k, (a, b, c) in enumerate(zip(ref, num, comp, strict=True)):
        assert a == b == c, f"tick {k}"
    assert any(c[1].duty_right != 0 for c in ref)  # the team drove


def test_the_calibration_reaches_the_smc_of_every_kind_of_agents(monkeypatch: pytest.MonkeyPatch) -> None:
    """The calibrated robots' commands differ from those of a controller without per-wheel SMC (the
    twin alone calibrated) from the first driving tick, in every implementation."""
    cfg = load_lab_config(DEMO).controller
    wheels = _team_wheels()
    for kind in ("per-agent", "numpy", "compiled"):
        if kind == "numpy":
            monkeypatch.setenv(batch_kernel.ENV, "numpy")
        own = TeamController([1, 2, 3, 4], cfg, agents="per-agent" if kind == "per-agent" else "batched",
                             wheel_params=wheels)
        plain = TeamController([1, 2, 3, 4], cfg, agents="per-agent" if kind == "per-agent" else "batched",
                               wheel_params=wheels)
        monkeypatch.delenv(batch_kernel.ENV, raising=False)
        if plain.batch is not None:  # the SMC's model back to nominal, the twin's kept
            plain.batch.smc.wheel[...] = wheel_table(4, cfg.robot.motor)
            plain.batch.smc.calibrated = False
        else:
            for a in plain.agents.values():
                a.smc.wheels = None  # type: ignore[union-attr]
        differ = {r: False for r in (1, 2, 3, 4)}
        for k in range(40):
            t = (k + 1) * DT
            meas = {r: Measurement(0.05 * t, 0.75 - 0.5 * (r - 1), 0.0, 2.0, 2.0, t - DT, battery_voltage=6.0,
                                   gyro_z=0.0, pose_stamp=t - DT) for r in (1, 2, 3, 4)}
            a, b = own.tick(meas, DT), plain.tick(meas, DT)
            for r in (1, 3):
                differ[r] = differ[r] or a[r] != b[r]
        assert differ[1] and differ[3], kind
