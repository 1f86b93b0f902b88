"""NoiseAdapter: covariance matching on synthetic innovations of known variance (deterministic seeds).

The innovations are drawn as ν ~ N(0, h + R_true) with h = H P⁻ Hᵀ given, which is exactly what a
consistent filter produces; the adapter must find R_true, stay in its bounds and ignore what it is
told to ignore.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from host.errors import ConfigError, EstimatorError
from host.estimation.noise import NoiseAdapter, NoiseConfig, chi2_1_gate, chi2_mean_upper, truncation_factor

R0 = np.array([0.005**2, 0.005**2, 0.01**2, 0.1**2, 0.1**2])  # (M,) the bank's configured defaults
M = R0.size
CFG = NoiseConfig(r_min_scale=0.1)  # a floor low enough to learn a sensor quieter than configured
N = CFG.startup_samples


def draw(rng: np.random.Generator, r_true: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """n steps of (innov, hph), each of shape (n, B, M), consistent with variance r_true (B, M)."""
    hph = rng.uniform(0.1, 0.6, (n, *r_true.shape)) * r_true
    innov = rng.standard_normal((n, *r_true.shape)) * np.sqrt(hph + r_true)
    return innov, hph


def feed(ad: NoiseAdapter, innov: np.ndarray, hph: np.ndarray, ok: np.ndarray | None = None) -> None:
    """observe() every step of innov, hph (n, B, M) for all robots."""
    rows = np.arange(innov.shape[1])
    mask = np.ones(innov.shape[1:], dtype=bool) if ok is None else ok
    for nu, h in zip(innov, hph, strict=True):
        ad.observe(rows, nu, h, mask)


def ready_adapter(B: int, seed: int, scale: float = 1.0, cfg: NoiseConfig = CFG) -> NoiseAdapter:
    """An adapter whose start-up windows are complete, on data of variance scale · R0."""
    ad = NoiseAdapter(B, R0, cfg)
    innov, hph = draw(np.random.default_rng(seed), np.broadcast_to(scale * R0, (B, M)), cfg.startup_samples)
    feed(ad, innov, hph)
    assert ad.ready.all() and ad.startup_done.all()
    return ad


# -- the statistics helpers ------------------------------------------------------------------------

def test_gate_and_truncation_factor_match_numerical_integration() -> None:
    c = chi2_1_gate(1e-3)
    assert c == pytest.approx(10.8276, abs=1e-4)  # the tabulated χ²₁ 0.999 quantile
    # κ = E[z | z ≤ c] for z ~ χ²₁, by quadrature on x = t² (z = t², t ~ N(0, 1) on [0, √c])
    t = np.linspace(0.0, math.sqrt(c), 200_001)
    phi = np.exp(-0.5 * t * t)
    kappa = np.trapezoid(t * t * phi, t) / np.trapezoid(phi, t)
    assert truncation_factor(c) == pytest.approx(kappa, rel=1e-9)
    assert truncation_factor(c) == pytest.approx(0.98829, abs=1e-5)


def test_segment_quantile_matches_the_tabulated_chi2() -> None:
    # χ²_20 and χ²_10 upper 0.1 % points are 45.315 and 29.588
    np.testing.assert_allclose(chi2_mean_upper(np.array([20, 10]), 1e-3), [45.315 / 20, 29.588 / 10],
                               rtol=1e-2)


# -- convergence -----------------------------------------------------------------------------------

# Measured with these seeds (|r/R_true − 1| over 64 robots × 5 components, h = 0.1–0.6 R_true):
#   after the 100-sample window:   p50 0.13–0.15, p95 0.40–0.42, max 0.62–0.67, mean bias −1.5 %…0
#   after 1600 samples (+ 3/λ):    p50 0.04,      p95 0.12–0.13, max 0.20–0.23, mean bias < 0.3 %
# (the window's spread is the sample variance's own, √(2/N)·(1 + h/R) ≈ 0.19 for N = 100).  The
# tolerances are those figures with a margin; the mean-bias checks catch a missing − H P⁻ Hᵀ
# (+35 %) or a tracking gate without the κ correction (−1.2 %).
@pytest.mark.parametrize(("scale", "seed"), [(0.5, 11), (1.0, 12), (4.0, 13)])
def test_r_converges_to_the_true_variance(scale: float, seed: int) -> None:
    B = 64
    r_true = np.broadcast_to(scale * R0, (B, M))
    rng = np.random.default_rng(seed)
    ad = NoiseAdapter(B, R0, CFG)
    innov, hph = draw(rng, r_true, N)
    feed(ad, innov, hph)
    assert ad.ready.all() and ad.startup_done.all()
    err = np.abs(ad.r / r_true - 1.0)
    assert np.median(err) < 0.20
    assert np.quantile(err, 0.95) < 0.50
    assert err.max() < 0.85
    assert abs(np.mean(ad.r_window / r_true) - 1.0) < 0.03  # the window estimate is unbiased
    innov, hph = draw(rng, r_true, 1500)
    feed(ad, innov, hph)
    err = np.abs(ad.r / r_true - 1.0)
    assert np.median(err) < 0.06
    assert np.quantile(err, 0.95) < 0.17
    assert err.max() < 0.30
    assert abs(np.mean(ad.r / r_true) - 1.0) < 0.008
    assert np.all(ad.samples == N + 1500 - ad.gated)  # every valid sample either adapted or was gated


def test_nis_is_calibrated_after_learning_a_noise_three_times_the_configured() -> None:
    """The issue's case: localisation and IMU 3× noisier (9× variance) than configured."""
    B = 4
    r_true = np.broadcast_to(9.0 * R0, (B, M))
    rng = np.random.default_rng(21)
    ad = NoiseAdapter(B, R0, CFG)
    feed(ad, *draw(rng, r_true, N + 1000))
    innov, hph = draw(rng, r_true, 2000)
    nis = np.empty((2000, B, M))
    rows = np.arange(B)
    for i, (nu, h) in enumerate(zip(innov, hph, strict=True)):
        nis[i] = nu * nu / (h + ad.r)  # what the hypothesis test sees with the learnt R
        ad.observe(rows, nu, h, np.ones((B, M), dtype=bool))
        np.testing.assert_array_equal(ad.nis, nis[i])  # the read-out: normalised with the r it was given
    mean = nis.mean(axis=0)  # (B, M): χ²₁ average over 2000 samples, 1 ± 2.58·√(2/2000) = 1 ± 0.082
    assert np.all(np.abs(mean - 1.0) < 0.15)
    # with the configured R instead the NIS would average ≈ 2.9 here (h = 0.1–0.6 R_true): far outside
    assert np.all((innov**2 / (hph + R0)).mean(axis=0) > 2.5)


def fill_windows(ad: NoiseAdapter, innov: np.ndarray, hph: np.ndarray) -> None:
    """observe() steps of innov, hph (n, B, M) until every start-up window is full."""
    B = innov.shape[1]
    for nu, h in zip(innov, hph, strict=True):
        if ad.ready.all():
            return
        ad.observe(np.arange(B), nu, h, np.ones((B, M), dtype=bool))
    raise AssertionError("the windows did not fill")


# Measured (seeds 5, 6, 7; 32 robots × 5 components): 30 % of the window at 20× the variance: window
# error p50 0.17, p95 0.47, mean +1.3 % (a plain mean would be ≈ +570 %); 30 % at 4×: p50 0.31,
# p95 1.06, mean +27 % (leaks in part, on the safe side); clean: p50 0.13, p95 0.39, mean +0.8 %.
def test_startup_window_ignores_an_acceleration_transient() -> None:
    """The first 30 % of the window carry a model error 20× the noise: the segment median keeps it out."""
    B = 32
    r_true = np.broadcast_to(R0, (B, M))
    rng = np.random.default_rng(5)
    innov, hph = draw(rng, r_true, 2 * N)
    innov[: 3 * N // 10] *= math.sqrt(20.0)
    naive = (innov[:N] ** 2 - hph[:N]).mean(axis=0)  # a plain covariance-matching mean over the window
    assert np.all(naive > 3.0 * r_true)  # the data really is contaminated
    ad = NoiseAdapter(B, R0, CFG)
    fill_windows(ad, innov, hph)
    err = np.abs(ad.r_window / r_true - 1.0)
    assert np.median(err) < 0.22
    assert np.quantile(err, 0.95) < 0.60
    assert abs(np.mean(ad.r_window / r_true) - 1.0) < 0.08


def test_a_mild_transient_that_leaks_into_the_window_is_tracked_away() -> None:
    """30 % of the window at 4× the noise leaks in part (over-estimate, the safe side); tracking then
    brings r back to the truth within 3/λ samples."""
    B = 32
    r_true = np.broadcast_to(R0, (B, M))
    rng = np.random.default_rng(6)
    innov, hph = draw(rng, r_true, 2 * N)
    innov[: 3 * N // 10] *= 2.0
    ad = NoiseAdapter(B, R0, CFG)
    fill_windows(ad, innov, hph)
    assert np.mean(ad.r_window / r_true) > 1.05  # it did leak
    feed(ad, *draw(rng, r_true, int(3 / CFG.forgetting)))
    err = np.abs(ad.r / r_true - 1.0)
    assert np.quantile(err, 0.95) < 0.2
    assert abs(np.mean(ad.r / r_true) - 1.0) < 0.03


def test_provisional_r_during_the_startup_is_never_below_the_configuration() -> None:
    B = 8
    ad = NoiseAdapter(B, R0, CFG)
    rng = np.random.default_rng(8)
    innov, hph = draw(rng, np.broadcast_to(0.3 * R0, (B, M)), N - 1)
    for step in range(N - 1):
        ad.observe(np.arange(B), innov[step], hph[step], np.ones((B, M), dtype=bool))
        assert np.all(ad.r >= R0) and not ad.ready.any() and not ad.startup_done.any()
    assert np.all(np.isnan(ad.r_window))
    ad.observe(np.arange(B), innov[0], hph[0], np.ones((B, M), dtype=bool))
    assert ad.startup_done.all() and np.all(ad.r < R0)  # learnt: quieter than configured


# -- bounds ----------------------------------------------------------------------------------------

def test_bounds_clip_a_noise_beyond_the_ceiling_and_below_the_floor() -> None:
    B = 6
    scale = np.array([100.0, 100.0, 100.0, 0.001, 0.001, 0.001])[:, None]  # far out on both sides
    r_true = scale * R0
    rng = np.random.default_rng(9)
    ad = NoiseAdapter(B, R0, CFG)
    feed(ad, *draw(rng, r_true, N + 500))
    ceiling, floor = CFG.r_max_scale * R0, CFG.r_min_scale * R0
    assert np.all(ad.r[:3] <= ceiling) and np.all(ad.r[:3] > 0.97 * ceiling)  # pinned at the ceiling
    np.testing.assert_array_equal(ad.r_window[:3], np.broadcast_to(ceiling, (3, M)))
    np.testing.assert_array_equal(ad.r[3:], np.broadcast_to(floor, (3, M)))  # e < floor: clipped each time


def test_the_default_floor_only_ever_raises_the_configured_values() -> None:
    """NoiseConfig() keeps R ≥ the configuration: a quieter sensor leaves r ≈ r₀, a noisier one is learnt."""
    cfg = NoiseConfig()
    assert cfg.r_min_scale == 1.0
    B = 16
    scale = np.where(np.arange(B) < B // 2, 0.5, 4.0)[:, None]  # half quieter, half noisier
    r_true = scale * R0
    ad = NoiseAdapter(B, R0, cfg)
    feed(ad, *draw(np.random.default_rng(121), r_true, cfg.startup_samples + 1500))
    assert ad.startup_done.all()
    quiet = ad.r[: B // 2] / R0  # learnt 0.5, held at the floor (the EWMA's upper swings pass it)
    assert np.all(quiet >= 1.0) and np.all(quiet < 1.15) and np.mean(quiet == 1.0) > 0.5
    err = np.abs(ad.r[B // 2 :] / r_true[B // 2 :] - 1.0)
    assert err.max() < 0.3


hostile = st.one_of(st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, 5e-324, 1e-300, 1e155, 1e300]),
                    st.floats(allow_nan=True, allow_infinity=True, width=64),
                    st.floats(min_value=-1.0, max_value=1.0))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.lists(hostile, min_size=M, max_size=M),
                          st.lists(hostile, min_size=M, max_size=M),
                          st.lists(st.booleans(), min_size=M, max_size=M)),
                min_size=1, max_size=40),
       st.sampled_from([0.3, 1.0, 30.0]))
def test_r_stays_finite_and_in_bounds_whatever_the_input(steps: list, scale: float) -> None:
    cfg = NoiseConfig(startup_samples=10, startup_segments=2)
    ad = ready_adapter(1, seed=4, scale=scale, cfg=cfg)
    lo = np.maximum(cfg.r_min_scale * R0, ad.r_window[0] / cfg.track_ratio_max)
    hi = np.minimum(cfg.r_max_scale * R0, ad.r_window[0] * cfg.track_ratio_max)
    for nu, h, ok in steps:
        before = ad.r[0].copy()
        with np.errstate(over="ignore", invalid="ignore"):
            valid = np.array(ok) & np.isfinite(np.square(nu)) & np.isfinite(h) & (np.array(h) >= 0)
        ad.observe(np.array([0]), np.array([nu]), np.array([h]), np.array([ok]))
        assert np.all(np.isfinite(ad.r))
        assert np.all(ad.r[0] >= lo) and np.all(ad.r[0] <= hi)
        np.testing.assert_array_equal(ad.r[0][~valid], before[~valid])  # invalid entries change nothing


def test_an_incipient_ramp_is_absorbed_only_up_to_the_tracking_ratio() -> None:
    """The hard case: a bias growing so slowly that no sample is gated.  R follows it, but never past
    track_ratio_max × the start-up estimate, after which the bias shows in full."""
    B = 4
    ad = ready_adapter(B, seed=31)
    r_win = ad.r_window.copy()
    rng = np.random.default_rng(32)
    n = 6000
    innov, hph = draw(rng, np.broadcast_to(R0, (B, M)), n)
    ramp = np.linspace(0.0, 6.0, n)[:, None, None] * np.sqrt(R0)  # bias up to 6 σ over 60 s
    feed(ad, innov + ramp, hph)
    assert ad.gated.sum() > 0  # at the end the ramp is beyond the gate
    # absorbed up to the bound, no further
    np.testing.assert_allclose(ad.r, r_win * CFG.track_ratio_max, rtol=1e-12)


# -- the fault must not be learnt ------------------------------------------------------------------

def test_gated_outliers_do_not_move_r() -> None:
    B = 4
    ad = ready_adapter(B, seed=41)
    before = ad.r.copy()
    samples = ad.samples.copy()
    rng = np.random.default_rng(42)
    hph = 0.3 * np.broadcast_to(R0, (B, M))
    sign = np.where(rng.random((200, B, M)) < 0.5, -1.0, 1.0)
    # every sample just beyond the gate: |ν| = 1.01 √(c (h + r))
    innov = sign * 1.01 * np.sqrt(ad.gate_c * (hph + before))
    feed(ad, innov, np.broadcast_to(hph, (200, B, M)))
    np.testing.assert_array_equal(ad.r, before)
    np.testing.assert_array_equal(ad.samples, samples)
    assert np.all(ad.gated >= 200)


def test_an_abrupt_fault_moves_r_at_most_by_the_documented_bound() -> None:
    """Ten samples (100 ms at 100 Hz) just under the gate raise r at most by
    (1 + λ (c/κ)(1 + h/r))^10, 25 % for h ≪ r."""
    B = 2
    ad = ready_adapter(B, seed=51)
    before = ad.r.copy()
    hph = 1e-3 * before
    innov = 0.999 * np.sqrt(ad.gate_c * (hph + before))
    for _ in range(10):
        ad.observe(np.arange(B), innov, hph, np.ones((B, M), dtype=bool))
    bound = (1.0 + CFG.forgetting * ad.gate_c / ad.kappa * (1.0 + 1e-3)) ** 10
    assert np.all(ad.r / before <= bound)
    assert np.all(ad.r / before > 1.15)  # and it does move: the bound is not vacuous
    assert bound < 1.26


def test_a_frozen_robot_keeps_r_through_a_fault_step() -> None:
    B = 3
    ad = ready_adapter(B, seed=61)
    before = ad.r.copy()
    ad.freeze(np.array([1]))
    rng = np.random.default_rng(62)
    innov, hph = draw(rng, np.broadcast_to(R0, (B, M)), 1000)
    feed(ad, 3.0 * innov, hph)  # the fault: innovations 3× larger (9× in variance), mostly under the gate
    np.testing.assert_array_equal(ad.r[1], before[1])
    assert np.all(ad.r[0] > 2.0 * before[0])  # the same data moves an unfrozen robot
    assert np.all(np.isfinite(ad.nis[1]))  # a frozen robot is still monitored
    ad.thaw(np.array([1]))
    feed(ad, *draw(rng, np.broadcast_to(R0, (B, M)), 1))
    assert np.all(ad.r[1] != before[1])  # adapts again


def test_adapt_mask_suspends_one_call_only() -> None:
    B = 2
    ad = ready_adapter(B, seed=71)
    before = ad.r.copy()
    rng = np.random.default_rng(72)
    innov, hph = draw(rng, np.broadcast_to(R0, (B, M)), 2)
    ok = np.ones((B, M), dtype=bool)
    ad.observe(np.arange(B), innov[0], hph[0], ok, adapt=np.array([True, False]))
    assert np.all(ad.r[0] != before[0])
    np.testing.assert_array_equal(ad.r[1], before[1])
    ad.observe(np.arange(B), innov[1], hph[1], ok)
    assert np.all(ad.r[1] != before[1])


def test_a_frozen_robot_does_not_fill_its_startup_window() -> None:
    ad = NoiseAdapter(2, R0, CFG)
    ad.freeze(np.array([0]))
    feed(ad, *draw(np.random.default_rng(73), np.broadcast_to(R0, (2, M)), N))
    assert not ad.startup_done[0] and np.all(ad.samples[0] == 0) and np.all(ad.r[0] == R0)
    assert ad.startup_done[1]


# -- masks and invalid input -----------------------------------------------------------------------

def test_masked_entries_are_not_updated() -> None:
    B = 4
    ad = NoiseAdapter(B, R0, CFG)
    rng = np.random.default_rng(81)
    innov, hph = draw(rng, np.broadcast_to(4.0 * R0, (B, M)), N + 300)
    ok = np.ones((B, M), dtype=bool)
    ok[:, 2] = False  # the heading is never measured
    ok[3, :] = False  # robot 3 is never measured
    innov[:, :, 2] = 1e3  # garbage where unmeasured
    innov[:, 3, :] = np.nan
    feed(ad, innov, hph, ok)
    np.testing.assert_array_equal(ad.r[:, 2], np.full(B, R0[2]))
    np.testing.assert_array_equal(ad.r[3], R0)
    assert np.all(ad.samples[:, 2] == 0) and np.all(ad.samples[3] == 0)
    assert np.all(ad.invalid == 0) and np.all(ad.gated[:, 2] == 0)
    assert not ad.ready[:, 2].any() and not ad.ready[3].any()
    assert np.all(ad.r[:3, [0, 1, 3, 4]] > 2.0 * R0[[0, 1, 3, 4]])  # the measured entries did learn
    # a component never measured does not hold a robot's start-up back; a robot never measured is not done
    np.testing.assert_array_equal(ad.startup_done, [True, True, True, False])


def test_a_subset_of_rows_touches_only_those_robots() -> None:
    B = 5
    ad = ready_adapter(B, seed=85)
    before = ad.r.copy()
    rng = np.random.default_rng(86)
    innov, hph = draw(rng, np.broadcast_to(R0, (2, M)), 1)
    ad.observe(np.array([3, 1]), innov[0], hph[0], np.ones((2, M), dtype=bool))
    np.testing.assert_array_equal(ad.r[[0, 2, 4]], before[[0, 2, 4]])
    assert np.all(ad.r[[1, 3]] != before[[1, 3]])


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, 1e200])
def test_non_finite_values_never_reach_r(bad: float) -> None:
    B = 2
    for phase in ("startup", "tracking"):
        ad = NoiseAdapter(B, R0, CFG) if phase == "startup" else ready_adapter(B, seed=91)
        before = ad.r.copy()
        innov = np.zeros((B, M))
        innov[0, :] = bad  # 1e200 squares to inf
        hph = np.full((B, M), 1e-6)
        hph[1, :] = -1e-6 if bad == 1e200 else bad  # a negative or non-finite variance is invalid too
        ad.observe(np.arange(B), innov, hph, np.ones((B, M), dtype=bool))
        np.testing.assert_array_equal(ad.r, before)
        assert np.all(ad.invalid[:, :] == 1)
        assert np.all(np.isfinite(ad.r))


# -- shapes and configuration ----------------------------------------------------------------------

def _args(k: int = 2) -> dict[str, np.ndarray]:
    return {"rows": np.arange(k), "innov": np.zeros((k, M)), "hph": np.zeros((k, M)),
            "ok": np.ones((k, M), dtype=bool)}


@pytest.mark.parametrize(("key", "value"), [
    ("rows", np.array([[0, 1]])),  # 2-D
    ("rows", np.array([0.0, 1.0])),  # float indices
    ("rows", np.array([0, 0])),  # duplicate
    ("rows", np.array([0, 2])),  # out of range
    ("rows", np.array([-1, 0])),  # negative
    ("innov", np.zeros((2, M - 1))),
    ("innov", np.zeros((M, 2))),
    ("innov", np.zeros(2 * M)),
    ("hph", np.zeros((3, M))),
    ("ok", np.ones((2, M))),  # not bool
    ("ok", np.ones((2, M + 1), dtype=bool)),
    ("innov", np.full((2, M), "x")),  # not numbers
])
def test_bad_shapes_raise_estimator_error(key: str, value: np.ndarray) -> None:
    ad = NoiseAdapter(2, R0, CFG)
    args = _args()
    args[key] = value
    with pytest.raises(EstimatorError):
        ad.observe(**args)
    np.testing.assert_array_equal(ad.r, np.broadcast_to(R0, (2, M)))


def test_bad_adapt_mask_and_constructor_arguments_raise() -> None:
    ad = NoiseAdapter(2, R0, CFG)
    with pytest.raises(EstimatorError):
        ad.observe(**_args(), adapt=np.ones(3, dtype=bool))
    with pytest.raises(EstimatorError):
        ad.observe(**_args(), adapt=np.ones(2))
    with pytest.raises(EstimatorError):
        ad.freeze(np.array([5]))
    for r0 in (np.zeros(M), -R0, np.array([np.nan, 1.0]), R0[None, :], np.array([])):
        with pytest.raises(EstimatorError):
            NoiseAdapter(2, r0, CFG)
    for n in (0, -1, True, 2.0):
        with pytest.raises(EstimatorError):
            NoiseAdapter(n, R0, CFG)  # type: ignore[arg-type]


def test_an_empty_step_is_accepted_and_changes_nothing() -> None:
    ad = NoiseAdapter(2, R0, CFG)
    ad.observe(np.array([], dtype=int), np.zeros((0, M)), np.zeros((0, M)), np.zeros((0, M), dtype=bool))
    np.testing.assert_array_equal(ad.r, np.broadcast_to(R0, (2, M)))


@pytest.mark.parametrize(("data", "key"), [
    ({"mode": "learned"}, "noise.mode"),
    ({"startup_samples": 3}, "noise.startup_samples"),
    ({"forgetting": 0.0}, "noise.forgetting"),
    ({"forgetting": 0.7}, "noise.forgetting"),
    ({"r_min_scale": 2.0}, "noise.r_min_scale"),
    ({"r_max_scale": 0.5}, "noise.r_max_scale"),
    ({"r_max_scale": math.inf}, "NoiseConfig.r_max_scale"),  # non-finite: refused by the converter
    ({"track_ratio_max": 0.9}, "noise.track_ratio_max"),
    ({"gate": 0.0}, "noise.gate"),
    ({"gate": 0.6}, "noise.gate"),
    ({"forget": 0.1}, "NoiseConfig.forget"),  # unknown key
    ({"startup_samples": 2.5}, "NoiseConfig.startup_samples"),  # wrong type
])
def test_config_errors_name_the_key(data: dict, key: str) -> None:
    with pytest.raises(ConfigError) as err:
        NoiseConfig.from_dict(data)
    assert err.value.key == key


def test_fixed_mode_keeps_the_configured_values() -> None:
    B = 3
    cfg = NoiseConfig(mode="fixed")
    ad = NoiseAdapter(B, R0, cfg)
    assert ad.startup_done.all() and ad.ready.all()
    innov, hph = draw(np.random.default_rng(101), np.broadcast_to(9.0 * R0, (B, M)), 300)
    feed(ad, innov, hph)
    np.testing.assert_array_equal(ad.r, np.broadcast_to(R0, (B, M)))
    assert np.all(np.isfinite(ad.nis)) and ad.gated.sum() > 0  # still monitored


def test_reset_restarts_the_window() -> None:
    ad = ready_adapter(2, seed=111, scale=4.0)
    ad.reset(np.array([1]))
    np.testing.assert_array_equal(ad.r[1], R0)
    assert not ad.startup_done[1] and ad.startup_done[0] and np.all(ad.samples[1] == 0)
    assert not ad.ready[1].any() and np.all(np.isnan(ad.r_window[1]))
    innov, hph = draw(np.random.default_rng(112), np.broadcast_to(R0, (2, M)), N)
    feed(ad, innov[:-1], hph[:-1])
    assert not ad.startup_done[1]
    feed(ad, innov[-1:], hph[-1:])
    assert ad.startup_done[1]
    assert np.all(ad.r_window[1] < 2.0 * R0)  # learnt afresh (it was 4× before the reset)
    assert np.all(ad.r_window[0] > 2.0 * R0)  # the other robot kept its own
