"""DelayedInputs and predict_pose: the EKF input at the sample's time, the estimate carried to now."""

from __future__ import annotations

import math

import numpy as np
import pytest

from host.control.config import RobotModelConfig
from host.control.dynamics import WheelDynamics
from host.control.motor_model import HealthyMotorTwin
from host.estimation.latency import DelayedInputs, predict_pose


def make(lag: int) -> DelayedInputs:
    cfg = RobotModelConfig()
    return DelayedInputs(HealthyMotorTwin(1, cfg.motor, WheelDynamics.from_config(cfg)), 1, lag)


def test_lag_one_feeds_the_previous_interval_and_overrides_reintegrate() -> None:
    d = make(1)
    d.push(np.array([[0.5, 0.5]]), 0.01)
    assert d.sampled() is None and len(d.newer()) == 1
    d.push(np.array([[0.8, 0.8]]), 0.01)
    iv = d.sampled()
    assert iv is not None and iv.duty[0, 0] == 0.5  # the interval ending at the sample time
    assert [x.duty[0, 0] for x in d.newer()] == [0.8]
    before = d.now.copy()
    assert d.override(0, (0.0, 0.0))  # the robot says it did not drive then (a lost command)
    d.reintegrate()
    assert np.all(d.sampled().mean == 0.0)
    assert np.all(d.now < before)  # the present is recomputed from the corrected past
    assert not d.override(0, (0.0, 0.0))


def test_lag_zero_samples_the_newest_interval() -> None:
    d = make(0)
    d.push(np.array([[0.5, 0.5]]), 0.01)
    assert d.sampled() is d.window[-1] and d.newer() == []


def test_predict_pose_by_hand() -> None:
    d = make(0)
    d.push(np.array([[0.6, 0.4]]), 0.01)
    iv = d.window[-1]
    pose = np.array([[1.0, 2.0, 0.3]])
    out = predict_pose(pose, np.array([[0.5, 1.0]]), [iv], 0.033, 0.07)
    # θ̂ = 0.5 scales the drive-induced part of the right wheel only
    ur, ul = iv.mean[0, 0] - 0.5 * iv.drive_mean[0, 0], iv.mean[0, 1]
    assert iv.drive_mean[0, 0] > iv.mean[0, 0] > 0  # the friction share slows the wheel
    v, w = 0.033 / 2 * (ur + ul), 0.033 / 0.14 * (ur - ul)
    expected = [1.0 + 0.01 * v * math.cos(0.3), 2.0 + 0.01 * v * math.sin(0.3), 0.3 + 0.01 * w]
    assert out[0] == pytest.approx(expected)
