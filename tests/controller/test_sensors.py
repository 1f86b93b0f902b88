"""Every sensor, closed loop: pose absent, at 30 Hz or 50 ms late; the gyro's bias learnt; a dead motor.

The harness (tests/controller/harness.py) runs the team on sim_robot's physics with encoder speeds,
a biased gyro and a pose source whose rate and delay are set per test; robot 2 loses 40 % of its
right motor at 3 s.  Simulated time, seeded noise.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from host.estimation.config import FusionConfig
from host.team.config import TeamControllerConfig
from tests.controller.harness import Fault, run

BASE = TeamControllerConfig()
ONSET = 3.0


def config(horizon: int) -> TeamControllerConfig:
    """The defaults with the shipped gyro noise floor (host/demo.yaml, configs/lab4.yaml)."""
    ekf = replace(BASE.estimator.ekf, r_gyro=1.0e-5)
    est = replace(BASE.estimator, ekf=ekf, fusion=FusionConfig(horizon_ticks=horizon))
    return replace(BASE, estimator=est)


#: name: (pose_every ticks (0: no localisation), pose delay ticks, fusion horizon ticks)
POSE_CASES = {
    "absent": (0, 0, 2),
    "30Hz": (3, 0, 2),
    "late-50ms-dropped": (1, 5, 2),  # older than the horizon: counted, dropped; encoders + gyro diagnose
    "late-50ms-fused": (1, 5, 6),  # the horizon covers it: fused at its time
}


@pytest.mark.parametrize("case", list(POSE_CASES))
def test_diagnosis_with_the_pose_absent_slow_or_late(case: str) -> None:
    every, delay, horizon = POSE_CASES[case]
    res = run(config(horizon), ONSET + 1.5, seed=1, faults=(Fault(2, "right", 0.6, ONSET),),
              pose_every=every, pose_delay_ticks=delay)
    det = res.detected_at[2]
    assert det is not None and det - ONSET <= 0.01 * horizon + 0.04 + 1e-9, det
    iso = res.isolated_at[2]
    assert iso is not None and iso[1] == 1 and iso[0] - ONSET <= 0.01 * horizon + 0.1 + 1e-9
    assert abs(res.zeta[2][-1] - 0.4) <= 0.02
    assert all(res.detected_at[r] is None for r in (1, 3, 4))  # no false alarm on the healthy robots
    dof = res.nis[1][:, 1]
    too_old = res.fusion[1]["too_old"]
    if case == "absent":
        assert np.nanmax(dof) == 3  # wheels and gyro only
    elif case == "30Hz":
        assert set(np.unique(dof[dof > 0])) == {3, 6}  # the pose every third step
    elif case == "late-50ms-dropped":
        assert too_old >= 400 and np.nanmax(dof) == 3  # every pose counted and dropped
    else:
        assert too_old == 0 and np.nanmax(dof) == 6
    # the healthy robots' NIS stay consistent: mean NIS / dof near 1 (χ² with dof degrees of freedom)
    for r in (1, 3, 4):
        nis, d = res.nis[r][:, 0], res.nis[r][:, 1]
        ok = (d > 0) & (res.t > 1.0)
        assert np.mean(nis[ok]) / np.mean(d[ok]) < 1.5


def test_the_gyro_bias_is_learnt_from_encoders_and_gyro_alone() -> None:
    """b̂ absorbs the gyro's bias plus the motor model's own mean yaw-rate error on this trajectory
    (about −3 mrad/s in the harness); so two runs differing only in the gyro's bias must differ by
    that bias in b̂ (the exact-model case is tests/controller/test_estimator.py's)."""
    runs = {b: run(config(2), 4.0, seed=2, pose_every=0, gyro_bias=b) for b in (0.0, 0.006)}
    for r in (1, 2, 3, 4):
        learnt = runs[0.006].gyro_bias[r] - runs[0.0].gyro_bias[r]
        assert abs(learnt - 0.006) <= 0.0005, (r, learnt)
        assert runs[0.006].detected_at[r] is None and runs[0.0].detected_at[r] is None


def test_a_dead_motor_reads_zeta_at_least_0_95() -> None:
    res = run(config(2), ONSET + 1.0, seed=1, faults=(Fault(2, "right", 0.0, ONSET),))
    assert res.isolated_at[2] is not None and res.isolated_at[2][1] == 1
    assert res.zeta[2][-1] >= 0.95
    assert res.excluded[2] is not None
