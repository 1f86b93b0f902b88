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


def _window(lag: int, history: int, n: int, duty: float = 0.5) -> DelayedInputs:
    """n intervals of 10 ms, ticks 1..n ending at 0.01 · tick, all commanded at duty."""
    cfg = RobotModelConfig()
    d = DelayedInputs(HealthyMotorTwin(1, cfg.motor, WheelDynamics.from_config(cfg)), 1, lag, history)
    for k in range(1, n + 1):
        d.push(np.array([[duty, duty]]), 0.01, tick=k, t_end=0.01 * k)
    return d


def _duties(d: DelayedInputs) -> dict[int, float]:
    return {iv.tick: float(iv.duty[0, 0]) for iv in d.window}


def test_tick_at_finds_the_nearest_end_and_says_before_or_after_the_window() -> None:
    d = _window(2, 5, 10)  # window ticks 3..10
    assert d.tick_at(0.061) == 6 and d.tick_at(0.0649) == 6 and d.tick_at(0.1) == 10
    assert d.tick_at(0.0) == 2  # before the window: the tick before its oldest
    assert d.tick_at(0.2) is None  # after now


def test_a_report_covers_its_span_then_the_expired_stretch_then_nothing_else() -> None:
    d = _window(2, 8, 10)  # ticks 1..10
    before = d.now.copy()
    # held 0.2 from the sample ending tick 3 until tick 6 (expired), then off, up to tick 8's sample
    d.report(0, (0.2, 0.2), 0.08, (0.03, 0.06))
    assert d.apply_reports()
    assert _duties(d) == {1: 0.5, 2: 0.5, 3: 0.5, 4: 0.2, 5: 0.2, 6: 0.2, 7: 0.0, 8: 0.0, 9: 0.5, 10: 0.5}
    assert np.all(d.now < before)  # re-integrated
    assert not d.apply_reports()  # the queue is empty


def test_a_report_without_span_covers_back_to_the_previous_report() -> None:
    d = _window(2, 8, 10)
    d.report(0, (0.3, 0.3), 0.03)
    d.apply_reports()
    assert _duties(d)[3] == 0.3 and _duties(d)[4] == 0.5
    d.report(0, (0.1, 0.1), 0.07)  # the previous report's sample was tick 3: ticks 4..7
    d.apply_reports()
    assert [v for t, v in sorted(_duties(d).items()) if 3 <= t <= 8] == [0.3, 0.1, 0.1, 0.1, 0.1, 0.5]
    d.report(0, (0.9, 0.9), 0.05)  # an older sample than the last report: nothing to cover
    assert not d.apply_reports()


def test_a_report_of_a_sample_older_than_the_fusion_window_still_corrects_the_twin() -> None:
    # the fault-free campaign's false alarms: samples bunched by arrival jitter were too old to be
    # fused, their reports were dropped, and the next one re-covered their intervals with its duty
    d = _window(2, 12, 20)  # fusion window: ticks 18..20
    d.report(0, (0.3, 0.3), 0.15, (0.14, 0.15))
    d.report(0, (0.4, 0.4), 0.16, (0.15, 0.16))
    d.report(0, (0.6, 0.6), 0.19, (0.18, 0.19))
    d.apply_reports()
    got = _duties(d)
    assert (got[15], got[16], got[17], got[18], got[19]) == (0.3, 0.4, 0.5, 0.5, 0.6)
