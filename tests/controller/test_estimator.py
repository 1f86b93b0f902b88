"""The fault estimator on synthetic data: isolation, ζ, persistence, link awareness, recovery."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from host.errors import EstimatorError
from host.estimation.config import EstimatorConfig, HypothesisConfig
from host.estimation.estimator import LEFT_WHEEL, NO_FAULT, RIGHT_WHEEL, FaultEstimator
from host.estimation.severity import Severity
from tests.controller.synthetic import DT, L_HALF, R_WHEEL, run_synthetic


def run(cfg: EstimatorConfig, n_ticks: int, seed: int, fault=None, drop=None, m: int = 5):
    cfg = replace(cfg, ekf=replace(cfg.ekf, measure_wheel_speeds=m == 5))
    est = FaultEstimator(1, cfg, R_WHEEL, L_HALF)
    history = []
    for u, y, measured in run_synthetic(n_ticks, seed, fault=fault, drop=drop):
        est.step(y[:, :m], measured, u, u, DT)
        history.append(est.diagnosis(0))
    return est, history


@pytest.mark.parametrize("m", [3, 5])
@pytest.mark.parametrize(("wheel", "expect"), [(0, RIGHT_WHEEL), (1, LEFT_WHEEL)])
def test_the_faulty_side_wins(wheel: int, expect: int, m: int) -> None:
    _, hist = run(EstimatorConfig(), 800, seed=wheel + 10 * m, fault=(wheel, 0.6, 300), m=m)
    before, after = hist[299], hist[-1]
    assert before.isolated == NO_FAULT and not before.detected
    assert after.isolated == expect
    assert after.probabilities[expect] > 0.9
    assert after.zeta == pytest.approx(0.4, abs=0.05)
    assert after.severity == Severity.PARTIAL
    first = next(k for k, d in enumerate(hist) if d.isolated != NO_FAULT)
    assert hist[first].isolated == expect  # never isolated to the wrong side first
    assert first - 300 < 50  # within 0.5 s on this synthetic data


@pytest.mark.parametrize("m", [3, 5])
def test_fault_free_stays_fault_free(m: int) -> None:
    for seed in range(3):
        _, hist = run(EstimatorConfig(), 2000, seed=seed, m=m)
        assert max(d.p_fault for d in hist[10:]) < 0.9
        assert all(d.isolated == NO_FAULT and d.zeta == 0.0 for d in hist)


def test_severe_is_confirmed_after_persistence() -> None:
    cfg = EstimatorConfig()
    _, hist = run(cfg, 900, seed=4, fault=(1, 0.3, 300))
    assert hist[-1].severity == Severity.SEVERE and hist[-1].severe_confirmed
    k_sev = next(k for k, d in enumerate(hist) if d.severity == Severity.SEVERE)
    k_conf = next(k for k, d in enumerate(hist) if d.severe_confirmed)
    assert k_conf - k_sev >= cfg.severity.severe_samples - 1


def test_missing_ticks_leave_probabilities_untouched_and_are_recorded() -> None:
    est = FaultEstimator(1, EstimatorConfig(), R_WHEEL, L_HALF)
    gen = run_synthetic(400, 7, fault=(0, 0.4, 100))
    for _ in range(120):  # a fault is developing
        u, y, measured = next(gen)
        est.step(y, measured, u, u, DT)
    sigma, runs = est.sigma.copy(), (est.detect_run.copy(), est.iso_run.copy())
    x_before = est.bank.states().copy()
    for _ in range(30):  # 300 ms without telemetry
        u, y, _ = next(gen)
        est.step(y, np.array([False]), u, u, DT)
    np.testing.assert_array_equal(est.sigma, sigma)
    np.testing.assert_array_equal(est.detect_run, runs[0])
    np.testing.assert_array_equal(est.iso_run, runs[1])
    assert not np.array_equal(est.bank.states(), x_before)  # it did predict
    assert est.diagnosis(0).gap_count == 30 and not est.diagnosis(0).measured


def test_heavy_bursty_loss_never_raises_an_alarm() -> None:
    rng = np.random.default_rng(9)
    drop = np.zeros((1, 3000), dtype=bool)
    k = 0
    while k < 3000:  # bursts of 5-30 ticks, about 40 % of the time
        if rng.random() < 0.05:
            n = int(rng.integers(5, 30))
            drop[0, k:k + n] = True
            k += n
        k += 1
    for m in (3, 5):
        _, hist = run(EstimatorConfig(), 3000, seed=8, drop=drop, m=m)
        assert max(d.p_fault for d in hist[10:]) < 0.9
        assert all(d.isolated == NO_FAULT for d in hist)


def test_a_vanished_fault_is_cleared() -> None:
    cfg = EstimatorConfig(hypothesis=HypothesisConfig(recover_samples=100))
    est = FaultEstimator(1, cfg, R_WHEEL, L_HALF)
    faulty = run_synthetic(600, 3, fault=(0, 0.5, 100))
    for u, y, measured in faulty:
        est.step(y, measured, u, u, DT)
    assert est.diagnosis(0).isolated == RIGHT_WHEEL
    # the fault disappears: the same robot, now healthy (continue from the estimate's pose)
    healthy = run_synthetic(1500, 4)
    offset = est.pose[0].copy()
    cleared_at = None
    for k, (u, y, measured) in enumerate(healthy):
        y = y.copy()
        # rotate/translate the healthy run so it starts at the current estimate
        c, s = np.cos(offset[2]), np.sin(offset[2])
        x0, y0 = y[0, 0], y[0, 1]
        y[0, 0], y[0, 1] = offset[0] + c * x0 - s * y0, offset[1] + s * x0 + c * y0
        y[0, 2] = np.remainder(y[0, 2] + offset[2] + np.pi, 2 * np.pi) - np.pi
        est.step(y, measured, u, u, DT)
        if cleared_at is None and est.diagnosis(0).isolated == NO_FAULT:
            cleared_at = k
    assert cleared_at is not None and cleared_at >= cfg.hypothesis.recover_samples
    assert est.diagnosis(0).zeta == 0.0


def test_bad_shapes_are_refused() -> None:
    est = FaultEstimator(2, EstimatorConfig(), R_WHEEL, L_HALF)
    with pytest.raises(EstimatorError, match="shapes"):
        est.step(np.zeros((2, 7)), np.ones(2, dtype=bool), np.zeros((2, 2)), np.zeros((2, 2)), DT)
    with pytest.raises(EstimatorError, match="shapes"):
        est.step(np.zeros((3, 6)), np.ones(2, dtype=bool), np.zeros((2, 2)), np.zeros((2, 2)), DT)
    with pytest.raises(EstimatorError, match="dt"):
        est.step(np.zeros((2, 5)), np.ones(2, dtype=bool), np.zeros((2, 2)), np.zeros((2, 2)), 0.0)
