"""The safety filter's motor model per calibrated wheel (docs/safety.md §5, docs/bringup.md).

When the safety filter intervenes it turns the QP's wheel speeds back into duties through the motor
model (SafetyFilter.predict / duty_for / _duty_int).  With a calibration (TeamController(
wheel_params=...)) that is each wheel's own drive gain, damping and Coulomb friction, as in the SMC:
on the nominal model a 15 % weak wheel would miss the speed the barrier asked for by about 15 %.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from host.config import load_lab_config
from host.control.config import MotorModelConfig, RobotModelConfig, SmcConfig, TrackerConfig
from host.control.motor_model import DUTY_STEPS, WheelMotor, WheelParams
from host.control.safety_config import SafetyConfig
from host.control.safety_filter import SafetyFilter
from host.team.controller import TeamController

DT = 0.01
MOTOR = MotorModelConfig()
DEMO = Path(__file__).resolve().parents[2] / "host" / "demo.yaml"


def _wheel(gain: float, damping: float, coulomb: float, v_ref: float = 6.0) -> WheelMotor:
    return WheelMotor(MOTOR.drive_gain * gain, MOTOR.damping * damping, MOTOR.tau_coulomb * coulomb, v_ref)


def _nominal_as_calibration() -> WheelMotor:
    """The nominal wheel written as a calibration: drive gain k_t over v_ref r_a gives k_t·V/r_a."""
    return WheelMotor(MOTOR.k_t, MOTOR.damping, MOTOR.tau_coulomb, MOTOR.r_a)


def _filter(n: int, wheels: list[WheelParams | None] | None, compiled: bool = False) -> SafetyFilter:
    return SafetyFilter(n, SafetyConfig(), RobotModelConfig(), TrackerConfig(), SmcConfig(),
                        compiled=compiled, wheels=wheels)


def test_a_weak_wheels_duty_reaches_the_speed_asked_of_its_own_motor() -> None:
    weak = WheelParams(right=_wheel(0.85, 1.1, 1.3), left=_wheel(1.12, 0.9, 0.8))
    cal = _filter(2, [weak, None])
    nom = _filter(2, None)
    eta, theta, supply = [3.0, -2.0], [1.0, 1.0], 7.2
    a_cal = np.exp(-DT / cal.tau_w)[0].tolist()  # robot 0's wheels' own e^(−dt/T), as _filter gives
    a = float(np.exp(-DT / cal.tau))
    a_nom = (a, a)
    last = [150, -150]  # the duty limit allows 0..250 on the right wheel, −250..0 on the left
    for w0, w1 in ((3.3, -1.8), (2.7, -2.3), (3.1, -2.0)):
        q = cal._duty_int(w0, w1, eta, theta, supply, a_cal, last, 0)
        assert 0 < q[0] < 250 and -250 < q[1] < 0  # inside the limit: the motor model decides
        got = cal.predict(np.array([eta, eta]), np.array([q, q]) / DUTY_STEPS,
                          np.ones((2, 2)), np.array([supply, supply]), DT)[0]
        # the calibrated model reaches the asked speed to the duty's quantisation
        one_more = (np.array(q) + np.sign(q)) / DUTY_STEPS  # one COMMAND step further per wheel
        step = np.abs(cal.predict(np.array([eta, eta]), np.array([one_more, one_more]), np.ones((2, 2)),
                                  np.array([supply, supply]), DT)[0] - got)
        assert np.all(np.abs(got - [w0, w1]) <= step)
        # the nominal model's duty is not that (so a filter ignoring the calibration is caught)
        qn = nom._duty_int(w0, w1, eta, theta, supply, a_nom, last, 0)
        assert qn != q
    # an uncalibrated row of the same filter keeps the nominal floats
    for w0, w1 in ((3.3, -1.8), (2.7, -2.3)):
        assert cal._duty_int(w0, w1, eta, theta, supply, np.exp(-DT / cal.tau_w)[1].tolist(), last, 1) == \
            nom._duty_int(w0, w1, eta, theta, supply, a_nom, last, 1)


def test_predict_and_duty_for_are_inverse_per_wheel() -> None:
    weak = WheelParams(right=_wheel(0.85, 1.15, 1.4), left=_wheel(0.95, 0.85, 0.7))
    f = _filter(1, [weak])
    eta = np.array([2.0, 1.0])
    target = np.array([2.4, 1.3])
    duty = f.duty_for(target, eta, np.ones(2), 7.0, DT, row=0)
    assert np.all(np.abs(duty) < 1.0)
    back = f.predict(eta[None], duty[None], np.ones((1, 2)), np.array([7.0]), DT)[0]
    np.testing.assert_allclose(back, target, rtol=1e-12, atol=1e-12)
    # the nominal inverse on the same wheels misses by the gain's error
    nominal = _filter(1, None).duty_for(target, eta, np.ones(2), 7.0, DT)
    assert np.all(np.abs(nominal - duty) > 1e-3)


def test_a_calibration_equal_to_the_nominal_motor_filters_a_crowded_team_the_same() -> None:
    """The calibrated path with nominal values gives the nominal filter's duties (to one COMMAND
    step where numpy's and math's exp may round differently)."""
    n = 6
    nominal = WheelParams(right=_nominal_as_calibration(), left=_nominal_as_calibration())
    cal = _filter(n, [nominal] * n)
    nom = _filter(n, None)
    assert cal.wheel is not None and cal.screen is None
    rng = np.random.default_rng(4)
    modified = 0
    for k in range(60):
        poses = np.column_stack([rng.uniform(-0.3, 0.3, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
        eta, duty = rng.normal(0.0, 6.0, (n, 2)), rng.integers(-255, 256, (n, 2))
        theta = np.ones((n, 2))
        on = np.ones(n, dtype=bool)
        args = (poses, eta, theta, np.full(n, 7.2), duty, on, on, on, on)
        a = cal.step(*args, DT, DT * (k + 1))
        b = nom.step(*args, DT, DT * (k + 1))
        assert np.max(np.abs(a - b)) <= 1
        modified += len(nom.last.modified)
    assert modified > 20  # the filter intervened: the comparison covered the motor model


def test_the_team_controller_gives_its_calibration_to_the_safety_filter() -> None:
    cfg = load_lab_config(DEMO).controller
    cfg = type(cfg)(**{**cfg.__dict__, "safety": SafetyConfig(enabled=True)})
    weak = WheelParams(right=_wheel(0.85, 1.1, 1.3), left=_wheel(1.0, 1.0, 1.0))
    ctl = TeamController([1, 2, 3, 4], cfg, wheel_params={2: weak})
    assert ctl.safety is not None and ctl.safety.wheel is not None
    np.testing.assert_allclose(ctl.safety.wheel[1, 0, :], (weak.right.drive_gain, weak.right.v_ref,
                                                           weak.right.damping, weak.right.tau_coulomb))
    assert ctl.safety.wheel[0, 0, 0] == MOTOR.k_t  # robot 1 nominal
    plain = TeamController([1, 2, 3, 4], cfg)
    assert plain.safety is not None and plain.safety.wheel is None


@pytest.mark.parametrize("count", [1, 3])
def test_a_calibration_of_the_wrong_size_is_refused(count: int) -> None:
    from host.errors import ControlError

    weak = WheelParams(right=_wheel(0.9, 1.0, 1.0), left=_wheel(0.9, 1.0, 1.0))
    with pytest.raises(ControlError, match="wheel models"):
        _filter(2, [weak] * count)
