"""Closed loop: TeamController + sim_robot.physics in-process, the paper's two cases and the
no-false-alarm runs.  Sensor noise (σ = √R on the pose, 0.05 rad/s on the wheels) and packet loss
are added by the harness from seeded generators.  Everything runs in simulated time."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from host.control.trajectory import TrajectoryConfig
from host.estimation.estimator import LEFT_WHEEL, RIGHT_WHEEL
from host.team.config import TeamControllerConfig
from sim_robot.physics import MotorParams, RobotParams
from tests.controller.harness import Fault, gilbert_elliott_mask, run

CFG = TeamControllerConfig()


def _report(name: str, **values: object) -> None:
    print(f"[closed-loop] {name}: " + ", ".join(f"{k}={v}" for k, v in values.items()))


def test_partial_fault_is_detected_isolated_estimated_and_the_team_slows() -> None:
    res = run(CFG, 30.0, seed=1, faults=(Fault(2, "right", 0.6, 20.0),))
    det = res.detected_at[2]
    assert det is not None and det - 20.0 <= 0.1 + 1e-9
    t_iso, side = res.isolated_at[2]
    assert side == RIGHT_WHEEL and t_iso - 20.0 < 0.2
    late = res.t >= 25.0
    zeta = res.zeta[2][late]
    assert np.all(np.abs(zeta - 0.40) <= 0.05)
    # team slowed to 1 − ζ̂ (ζ is re-broadcast when it moved by the 0.01 quantum, one tick late)
    assert np.all(np.abs(res.path_rate[late] - (1 - zeta)) < 0.015)
    assert np.all(res.path_rate[res.t < 19.99] == 1.0)
    assert all(res.detected_at[r] is None for r in (1, 3, 4))
    assert not any(res.excluded.values())
    after = res.t >= 20.0
    assert res.formation_error[after].max() < 0.05  # m, pairwise formation error stays bounded
    assert res.formation_error[late].max() < 0.01
    _report("partial", detection_delay_s=round(det - 20.0, 3), isolation_delay_s=round(t_iso - 20.0, 3),
            zeta_hat_mean=round(float(zeta.mean()), 4), zeta_hat_range=(round(float(zeta.min()), 4),
                                                                         round(float(zeta.max()), 4)),
            pace=round(float(res.path_rate[late].mean()), 4),
            formation_error_max_after_fault_m=round(float(res.formation_error[after].max()), 4),
            formation_error_max_steady_m=round(float(res.formation_error[late].max()), 4))


def test_partial_fault_pose_only_variant() -> None:
    """The paper's pose-only measurement: slower, still correct (bound 0.15 s as in docs/model.md §4)."""
    ekf = replace(CFG.estimator.ekf, measure_wheel_speeds=False)
    cfg = replace(CFG, estimator=replace(CFG.estimator, ekf=ekf))
    res = run(cfg, 26.0, seed=1, faults=(Fault(2, "right", 0.6, 20.0),))
    det = res.detected_at[2]
    assert det is not None and det - 20.0 <= 0.15
    assert res.isolated_at[2][1] == RIGHT_WHEEL
    zeta = res.zeta[2][res.t >= 23.0]
    assert np.all(np.abs(zeta - 0.40) <= 0.05)
    assert all(res.detected_at[r] is None for r in (1, 3, 4))
    _report("partial pose-only", detection_delay_s=round(det - 20.0, 3),
            isolation_delay_s=round(res.isolated_at[2][0] - 20.0, 3),
            zeta_hat_mean=round(float(zeta.mean()), 4))


def test_severe_fault_excludes_robot_2_and_the_others_reform_and_finish() -> None:
    cfg = replace(CFG, trajectory=TrajectoryConfig(kind="circle", radius=1.5, speed=0.2, duration=45.0))
    res = run(cfg, 52.0, seed=3, faults=(Fault(2, "left", 0.3, 25.0),))
    t_iso, side = res.isolated_at[2]
    assert side == LEFT_WHEEL
    t_exc = res.excluded[2]
    assert t_exc is not None and 25.0 < t_exc < 26.0
    assert all(res.excluded[r] is None and res.detected_at[r] is None for r in (1, 3, 4))
    assert res.members[-1] == (1, 3, 4)
    # robot 2 stopped after its exclusion
    final2, earlier2 = res.states[2][-1], res.states[2][-1000]
    assert abs(final2.omega_r) < 1e-3 and abs(final2.omega_l) < 1e-3
    assert np.hypot(final2.x - earlier2.x, final2.y - earlier2.y) < 1e-3
    # the three others finished in the triangle formation at the end of the path
    assert set(res.final_reference_error) == {1, 3, 4}
    assert max(res.final_reference_error.values()) < 0.02
    during = (res.t >= t_exc) & (res.t < t_exc + 8.0)  # the 3 s blend and catching up
    reformed = res.t >= t_exc + 8.0
    assert res.formation_error[during].max() < 0.25
    assert res.formation_error[reformed].max() < 0.01
    zeta_at_exc = float(res.zeta[2][np.searchsorted(res.t, t_exc)])
    _report("severe", isolation_delay_s=round(t_iso - 25.0, 3), exclusion_delay_s=round(t_exc - 25.0, 3),
            zeta_hat_at_exclusion=round(zeta_at_exc, 3),
            formation_error_max_while_reforming_m=round(float(res.formation_error[during].max()), 4),
            formation_error_max_after_reform_m=round(float(res.formation_error[reformed].max()), 4),
            final_position_error_m={r: round(v, 4) for r, v in res.final_reference_error.items()})


def test_a_vanished_partial_fault_restores_the_pace() -> None:
    res = run(CFG, 30.0, seed=2, faults=(Fault(2, "right", 0.6, 20.0, end=25.0),), metrics=False)
    assert res.isolated_at[2][1] == RIGHT_WHEEL
    assert np.all(res.path_rate[(res.t > 21.0) & (res.t < 25.0)] < 0.7)
    assert np.all(res.path_rate[res.t > 26.0] == 1.0)
    assert np.all(res.zeta[2][res.t > 26.0] < 0.1)


@pytest.mark.parametrize("seed", range(10))
def test_fault_free_60_s_gives_no_false_alarm(seed: int) -> None:
    res = run(CFG, 60.0, seed=100 + seed, metrics=False)
    assert all(v is None for v in res.detected_at.values())
    assert all(float(res.p_fault[r][10:].max()) < 0.5 for r in res.p_fault)
    assert np.all(res.path_rate == 1.0)


@pytest.mark.parametrize("seed", range(3))
def test_lossy_link_gives_no_false_alarm(seed: int) -> None:
    res = run(CFG, 60.0, seed=200 + seed, loss=0.2, burst_ticks=5.0, metrics=False)
    assert all(v is None for v in res.detected_at.values())
    assert all(float(res.p_fault[r][10:].max()) < 0.5 for r in res.p_fault)
    # the link really was lossy: about 20 % of the ticks had no measurement
    assert all(0.15 < g / 6000 < 0.25 for g in res.gaps.values())


def test_gilbert_elliott_mask_statistics() -> None:
    mask = gilbert_elliott_mask(np.random.default_rng(0), 200_000, 0.2, 5.0)
    assert mask.mean() == pytest.approx(0.2, abs=0.01)
    starts = np.flatnonzero(np.diff(mask.astype(int)) == 1)
    ends = np.flatnonzero(np.diff(mask.astype(int)) == -1)
    n = min(len(starts), len(ends))
    bursts = ends[1:n] - starts[1:n] if ends[0] < starts[0] else ends[:n] - starts[:n]
    assert bursts.mean() == pytest.approx(5.0, rel=0.05)  # 50 ms at 10 ms ticks


def test_lost_commands_reported_by_the_robot_give_no_false_alarm() -> None:
    """20 % of the commands lost in 50 ms bursts: the robot keeps its last command and says so."""
    res = run(CFG, 30.0, seed=300, downlink_loss=0.2, metrics=False)
    assert all(v is None for v in res.detected_at.values())
    assert all(float(res.p_fault[r][10:].max()) < 0.5 for r in res.p_fault)


def test_lost_commands_not_reported_would_look_like_faults() -> None:
    """The contrast that makes the previous test meaningful: the harness really loses commands."""
    res = run(CFG, 10.0, seed=300, downlink_loss=0.2, metrics=False, report_applied=False)
    assert any(v is not None for v in res.detected_at.values())


def test_two_faults_in_sequence_partial_then_severe() -> None:
    """Robot 2 loses 40 % on the right at 10 s, robot 4 70 % on the left at 16 s: the team keeps robot
    2's pace, excludes robot 4 and re-forms with 1, 2, 3."""
    res = run(CFG, 28.0, seed=5, faults=(Fault(2, "right", 0.6, 10.0), Fault(4, "left", 0.3, 16.0)))
    assert res.isolated_at[2][1] == RIGHT_WHEEL and res.isolated_at[4][1] == LEFT_WHEEL
    assert res.excluded[4] is not None and res.excluded[2] is None
    assert res.members[-1] == (1, 2, 3)
    late = res.t >= 24.0
    assert np.all(np.abs(res.path_rate[late] - 0.6) < 0.05)  # robot 2 still sets the pace
    assert res.formation_error[late].max() < 0.02
    assert res.detected_at[1] is None and res.detected_at[3] is None
    _report("two faults", robot2_isolated_s=round(res.isolated_at[2][0] - 10.0, 3),
            robot4_excluded_s=round(res.excluded[4] - 16.0, 3),
            pace=round(float(res.path_rate[late].mean()), 4),
            formation_error_max_late_m=round(float(res.formation_error[late].max()), 4))


def test_one_tick_telemetry_latency_is_compensated() -> None:
    """Samples arrive one tick late (ACK payloads); with link.latency_ticks = 1 the EKF runs at the
    sample's time and the partial case still meets its bounds, with no false alarm elsewhere."""
    cfg = replace(CFG, estimator=replace(CFG.estimator, link=replace(CFG.estimator.link, latency_ticks=1)))
    res = run(cfg, 26.0, seed=1, faults=(Fault(2, "right", 0.6, 20.0),), latency_ticks=1)
    assert res.detected_at[2] is not None and res.detected_at[2] - 20.0 <= 0.1 + 1e-9
    assert res.isolated_at[2][1] == RIGHT_WHEEL
    assert np.all(np.abs(res.zeta[2][res.t >= 23.0] - 0.40) <= 0.05)
    assert all(res.detected_at[r] is None for r in (1, 3, 4))
    assert res.formation_error[res.t >= 20.0].max() < 0.05
    _report("partial with 1-tick latency", detection_delay_s=round(res.detected_at[2] - 20.0, 3),
            formation_error_max_after_fault_m=round(float(res.formation_error[res.t >= 20.0].max()), 4))


def test_encoder_mean_wheel_speeds() -> None:
    """Wheel speeds from encoder counts are means over the tick: with ekf.wheel_speed_average the
    EKF compares them with the twin's mean; the partial case still meets its bounds."""
    ekf = replace(CFG.estimator.ekf, wheel_speed_average=True)
    cfg = replace(CFG, estimator=replace(CFG.estimator, ekf=ekf))
    res = run(cfg, 26.0, seed=4, faults=(Fault(2, "right", 0.6, 20.0),), encoder_speeds=True)
    assert res.detected_at[2] is not None and res.detected_at[2] - 20.0 <= 0.1 + 1e-9
    assert res.isolated_at[2][1] == RIGHT_WHEEL
    assert np.all(np.abs(res.zeta[2][res.t >= 23.0] - 0.40) <= 0.05)
    assert all(res.detected_at[r] is None for r in (1, 3, 4))
    assert all(float(res.p_fault[r][10:1999].max()) < 0.5 for r in res.p_fault)
    _report("partial, encoder mean speeds", detection_delay_s=round(res.detected_at[2] - 20.0, 3),
            zeta_hat_mean=round(float(res.zeta[2][res.t >= 23.0].mean()), 4))


def test_a_sagging_battery_reported_in_telemetry_is_not_a_fault() -> None:
    """Batteries at 5.7 V instead of 6 V: with the voltage reported (TELEMETRY.battery) the twin and
    the inverse motor model scale their drive; no false alarm, and the partial case is unbiased."""
    params = RobotParams(motor=replace(MotorParams(), v_supply=5.7))
    res = run(CFG, 26.0, seed=6, faults=(Fault(2, "right", 0.6, 20.0),), params=params, metrics=False)
    assert all(float(res.p_fault[r][10:1999].max()) < 0.5 for r in res.p_fault)
    assert res.detected_at[2] is not None and res.detected_at[2] - 20.0 <= 0.1 + 1e-9
    assert np.all(np.abs(res.zeta[2][res.t >= 23.0] - 0.40) <= 0.05)
    assert all(res.detected_at[r] is None for r in (1, 3, 4))
    # the contrast: the same sag, not reported, looks like a loss of effectiveness on every robot
    # (with R fixed: an adaptive R learns a model error present from the start as noise in its
    # start-up window, docs/estimator.md)
    fixed = replace(CFG, estimator=replace(CFG.estimator, noise=replace(CFG.estimator.noise, mode="fixed")))
    blind = run(fixed, 2.0, seed=6, params=params, metrics=False, report_battery=False)
    assert all(v is not None for v in blind.detected_at.values())
