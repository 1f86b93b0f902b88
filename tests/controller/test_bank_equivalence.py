"""The batched numpy bank must reproduce filterpy's per-object EKFs to 1e-9 over a long run."""

from __future__ import annotations

import numpy as np
import pytest

from host.estimation.config import EkfConfig, EstimatorConfig
from host.estimation.estimator import FaultEstimator
from tests.controller.synthetic import DT, L_HALF, R_WHEEL, run_synthetic

#: sensors fused: the paper's pose-only bank, pose + encoders, every sensor with R learnt from the
#: data, and encoders + gyro alone (no localisation), each with its own measured-component mask
VARIANTS = {
    "pose": dict(measure_wheel_speeds=False, measure_gyro=False),
    "pose+wheels": dict(measure_gyro=False),
    "all": dict(),
    "no-pose": dict(measure_pose=False),
}


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_batched_matches_filterpy_over_a_long_run_with_faults_and_gaps(variant: str) -> None:
    n_ticks, n_robots = 3000, 2
    rng = np.random.default_rng(11)
    drop = rng.random((n_robots, n_ticks)) < 0.15
    part = rng.random((n_robots, n_ticks, 6)) < 0.2  # components missing at random (a 30 Hz pose, …)
    ekf = EkfConfig(**VARIANTS[variant])
    est = {b: FaultEstimator(n_robots, EstimatorConfig(ekf=ekf, backend=b), R_WHEEL, L_HALF)
           for b in ("filterpy", "batched")}
    assert est["batched"].noise is not None  # the default: R adapted, so the adapter is compared too
    worst = 0.0
    for k, (u, y, measured) in enumerate(run_synthetic(n_ticks, 5, fault=(1, 0.4, 1200), drop=drop,
                                                       n_robots=n_robots)):
        dt = DT * (1.0 + 0.2 * np.sin(k))  # uneven ticks too
        d = 1.05 * u + 0.1  # drive parts: the friction share u − d is about −0.1 − 5 %
        y = np.where(part[:, k], np.nan, y)
        ug = 0.98 * u  # the gyro's sample sees a slightly different input than the encoders'
        for e in est.values():
            e.step(y, measured, u, u, dt, d, d, ug, 0.98 * d)
        a, b = est["filterpy"], est["batched"]
        worst = max(worst, float(np.abs(a.bank.states() - b.bank.states()).max()),
                    float(np.abs(a.bank.covariances() - b.bank.covariances()).max()),
                    float(np.abs(a.sigma - b.sigma).max()),
                    float(np.abs(a.r - b.r).max() / np.abs(b.r).max()),
                    float(np.nan_to_num(np.abs(a.nis - b.nis)).max() / 1e3))
        np.testing.assert_array_equal(np.isnan(a.nis), np.isnan(b.nis))
        np.testing.assert_array_equal(a.dof, b.dof)
        assert worst <= 1e-9, f"diverged at tick {k}: {worst}"
        if k % 500 == 0:
            for i in range(n_robots):
                da, db = a.diagnosis(i), b.diagnosis(i)
                assert (da.isolated, da.detected, da.severity) == (db.isolated, db.detected, db.severity)
    # the run did exercise a fault: robot 0's left filter won in both
    assert est["filterpy"].isolated[0] == 2 and est["batched"].isolated[0] == 2
