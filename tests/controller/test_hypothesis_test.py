"""The probability recursion: log domain, floor, renormalisation, mixture moments."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from host.estimation.hypothesis import apply_floor, mix, update_probabilities

FLOOR = 1e-3

logliks = st.lists(st.floats(min_value=-1e6, max_value=50.0, allow_nan=False), min_size=3, max_size=3)


@given(st.lists(logliks, min_size=1, max_size=60))
def test_probabilities_sum_to_one_and_respect_the_floor(seq: list[list[float]]) -> None:
    sigma = np.array([[1 - 2 * FLOOR, FLOOR, FLOOR]])
    for ll in seq:
        sigma = update_probabilities(sigma, np.array([ll]), FLOOR)
        assert math.isclose(float(sigma.sum()), 1.0, rel_tol=0, abs_tol=1e-12)
        assert np.all(sigma >= FLOOR * (1 - 1e-9))
        assert np.all(np.isfinite(sigma))


def test_one_bayes_step_by_hand() -> None:
    prior = np.array([[0.5, 0.3, 0.2]])
    p = np.array([0.1, 0.4, 0.2])  # likelihoods
    post = update_probabilities(prior, np.log(p)[None, :], FLOOR)
    expected = prior[0] * p / (prior[0] * p).sum()  # 0.05, 0.12, 0.04 over 0.21
    np.testing.assert_allclose(post[0], expected, rtol=1e-12)


def test_huge_negative_loglikelihoods_do_not_underflow() -> None:
    # e^-28000 is 0.0 in floating point; the log domain must still rank the hypotheses.
    post = update_probabilities(np.array([[1 / 3, 1 / 3, 1 / 3]]), np.array([[-28000.0, -27990.0, -29000.0]]),
                                FLOOR)
    assert post[0, 1] > 0.99
    assert math.isclose(post[0].sum(), 1.0)


def test_no_lock_out_after_long_evidence_against() -> None:
    sigma = np.array([[1 / 3, 1 / 3, 1 / 3]])
    for _ in range(5000):  # overwhelming evidence for hypothesis 1
        sigma = update_probabilities(sigma, np.array([[-50.0, 0.0, -50.0]]), FLOOR)
    assert sigma[0, 0] == FLOOR
    steps = 0
    while sigma[0, 0] < 0.9:  # now moderate evidence for hypothesis 0
        sigma = update_probabilities(sigma, np.array([[0.0, -2.0, -2.0]]), FLOOR)
        steps += 1
        assert steps < 10
    # log(0.9/0.1 / FLOOR) / 2 ≈ 4.6 steps would be needed from the floor
    assert steps == 5


def test_floor_projection_by_hand() -> None:
    out = apply_floor(np.array([[0.9995, 0.0004, 0.0001]]), FLOOR)
    # both small ones raised to the floor, the big one takes the rest
    np.testing.assert_allclose(out[0], [1 - 2 * FLOOR, FLOOR, FLOOR], rtol=1e-12)


def test_mixture_moments_by_hand() -> None:
    states = np.array([[[0.0, 0.0, 0.1, 1.0], [2.0, 0.0, 0.3, 0.5], [0.0, 4.0, 0.1, 0.8]]])
    covs = np.broadcast_to(np.eye(4) * 0.01, (1, 3, 4, 4)).copy()
    sigma = np.array([[0.5, 0.25, 0.25]])
    mean, cov = mix(states, covs, sigma)
    np.testing.assert_allclose(mean[0], [0.5, 1.0, 0.15, 0.825])
    # x variance: 0.01 + Σσ(x_j − 0.5)² = 0.01 + 0.5·0.25 + 0.25·2.25 + 0.25·0.25 = 0.76
    assert math.isclose(cov[0, 0, 0], 0.76)
    # x–y covariance: Σσ (x_j − 0.5)(y_j − 1) = 0.5·0.5 + 0.25·(1.5)(−1) + 0.25(−0.5)(3) = −0.5
    assert math.isclose(cov[0, 0, 1], -0.5)


def test_mixture_heading_across_pi() -> None:
    states = np.zeros((1, 3, 4))
    states[0, :, 2] = [math.pi - 0.01, -math.pi + 0.01, math.pi - 0.01]
    mean, _ = mix(states, np.zeros((1, 3, 4, 4)), np.array([[0.5, 0.5, 0.0]]))
    assert abs(abs(mean[0, 2]) - math.pi) < 1e-9  # not 0
