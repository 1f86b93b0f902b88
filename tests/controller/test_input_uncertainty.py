"""The twin's own uncertainty in the test: input_variance (timing, gain) and hypothesis.min_zeta."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from host.errors import ConfigError
from host.estimation.config import EkfConfig, EstimatorConfig, HypothesisConfig
from host.estimation.estimator import FaultEstimator, input_variance
from tests.controller.synthetic import DT, L_HALF, R_WHEEL, run_synthetic

RHO = R_WHEEL / (2 * L_HALF)


def test_input_variance_by_hand() -> None:
    omega0 = np.array([[4.0, 4.0], [5.0, 5.0]])
    end = np.array([[5.0, 3.0], [5.0, 5.0]])  # robot 0 in a transient, robot 1 steady and straight
    out = input_variance(omega0, end, 0.01, np.array([0.002, 0.004]), np.array([0.01, 0.03]), RHO)
    assert out.shape == (2, 6)
    assert np.all(out[:, :3] == 0.0)  # the pose rows are not the twin's
    # slopes +100 and −100 rad/s²: (0.002 · 100)² + (0.01 · u)²
    assert out[0, 3] == pytest.approx(0.2**2 + 0.05**2)
    assert out[0, 4] == pytest.approx(0.2**2 + 0.03**2)
    assert out[0, 5] == pytest.approx((0.004 * RHO * 200) ** 2 + (0.03 * RHO * 2) ** 2)
    # steady: no timing term; straight: no gyro gain term, the gyro keeps its full weight
    assert out[1, 3] == pytest.approx((0.01 * 5.0) ** 2)
    assert out[1, 5] == 0.0


def test_input_variance_enters_s_and_never_the_learnt_noise() -> None:
    cfg = EstimatorConfig()
    plain = FaultEstimator(1, cfg, R_WHEEL, L_HALF)
    wide = FaultEstimator(1, cfg, R_WHEEL, L_HALF)
    extra = np.zeros((1, 6))
    extra[0, 3:] = (0.3, 0.3, 0.01)
    rng = np.random.default_rng(7)
    for u, y, measured in run_synthetic(300, 3):
        plain.step(y, measured, u, u, DT)
        # the twin's own error, of exactly the variance declared: the wide filter's innovations carry it
        noisy = y + np.sqrt(extra) * rng.standard_normal(y.shape)
        wide.step(noisy, measured, u, u, DT, r_input=extra)
    # in S (r_used is what this step used: the adapter moved r a little after it)
    assert wide.r_used[0, 3:] == pytest.approx(wide.noise.r[0, 3:] + extra[0, 3:], rel=1e-2)
    assert wide.innovation_var[0, 0, 5] > plain.innovation_var[0, 0, 5] + 0.009
    # ... but the adapter's estimate stays the sensor's (not 30x it): it saw H P Hᵀ + r_input as the
    # prediction
    # (the window's estimate of a small R under 30x its variance of extra noise scatters, so the bound
    # is loose: learning the extra noise would put r at about extra itself)
    assert np.all(wide.noise.r[0, 3:] < 0.3 * extra[0, 3:])
    assert np.all(wide.noise.r[0, 3:] >= plain.noise.r[0, 3:])  # the floors hold in both


def _deciding(min_zeta: float, theta: float) -> int:
    """detect_run after 5 decisions with σ = (0.01, 0.98, 0.01) and the right filter's θ̂ = theta."""
    cfg = EstimatorConfig(hypothesis=HypothesisConfig(min_zeta=min_zeta))
    est = FaultEstimator(1, cfg, R_WHEEL, L_HALF)
    est.bank.states()[0, 1, 3] = theta
    est.sigma[0] = (0.01, 0.98, 0.01)
    for _ in range(5):
        est._decide(np.array([0]))
    return int(est.detect_run[0])


def test_min_zeta_keeps_a_twin_sized_loss_from_being_a_detection() -> None:
    assert _deciding(0.0, 0.98) == 5  # the paper's rule: the probability alone
    assert _deciding(0.05, 0.98) == 0  # a 2 % "loss" is the twin's own error
    assert _deciding(0.05, 0.75) == 5  # a real one is detected as before


def test_min_zeta_still_detects_a_fault_on_synthetic_data() -> None:
    cfg = EstimatorConfig(hypothesis=HypothesisConfig(min_zeta=0.05))
    cfg = replace(cfg, ekf=replace(cfg.ekf, measure_wheel_speeds=True))
    est = FaultEstimator(1, cfg, R_WHEEL, L_HALF)
    detected_at = None
    for k, (u, y, measured) in enumerate(run_synthetic(600, 5, fault=(0, 0.6, 300))):
        est.step(y[:, :5], measured, u, u, DT)
        if detected_at is None and est.diagnosis(0).detected:
            detected_at = k
    assert detected_at is not None and 300 <= detected_at < 350


@pytest.mark.parametrize(("key", "value"), [("wheel_timing_s", -0.001), ("gyro_timing_s", 1.0),
                                            ("wheel_model_error", -0.1), ("gyro_model_error", 1.5)])
def test_bad_uncertainty_settings_are_refused_by_name(key: str, value: float) -> None:
    with pytest.raises(ConfigError, match=key):
        EkfConfig(**{key: value})


def test_bad_min_zeta_is_refused_by_name() -> None:
    with pytest.raises(ConfigError, match="min_zeta"):
        HypothesisConfig(min_zeta=1.0)
