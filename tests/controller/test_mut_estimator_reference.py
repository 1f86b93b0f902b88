"""The estimator's numpy reference against the compiled step, on short seeded runs of several configurations.

Written for the mutation run (bench/mutation.py, issue 20): FaultEstimator.step runs compiled
(host/estimation/est_kernel.c) wherever the kernel builds, so the numpy reference that it mirrors
(FaultEstimator(..., compiled=False), DAFTC_ESTIMATOR=numpy: the fallback where there is no
compiler) only ran in the test_est_kernel.py mission (23 s) and in a few short runs of the demo
configuration.  Here the reference and the kernel take the same pseudo-random inputs (the
kernel's own self-check generator, with faults, gaps and unmeasured rows) for a few hundred steps in
the configurations the lab ships (adaptive and fixed noise, three team sizes, per-filter input
variance, per-robot or none, a non-nominal tick, a "measured" row with nothing finite in it);
every state and output array must be equal to the last bit, and the run must have gone through
detection, isolation and a restart.
"""

from __future__ import annotations

from dataclasses import fields, replace
from pathlib import Path

import numpy as np
import pytest

from host.config import load_lab_config
from host.estimation import est_kernel
from host.estimation.estimator import FaultEstimator

DEMO = Path(__file__).resolve().parents[2] / "host" / "demo.yaml"
LAB = Path(__file__).resolve().parents[2] / "configs" / "lab4.yaml"


def _same(a: FaultEstimator, b: FaultEstimator, where: str) -> None:
    assert est_kernel._same(a, b), where
    for name in ("pose", "pose_cov", "probabilities", "theta_hat", "zeta", "detected", "severe_confirmed",
                 "isolated", "initialised", "measured", "gap_count", "sigma"):
        x, y = getattr(a, name, None), getattr(b, name, None)
        if isinstance(x, np.ndarray):
            assert np.array_equal(x, y, equal_nan=True), f"{where}: {name}"
    if a.noise is not None:
        assert b.noise is not None
        for name in ("r", "ready", "samples", "gated", "invalid", "frozen"):
            assert np.array_equal(getattr(a.noise, name), getattr(b.noise, name), equal_nan=True), \
                f"{where}: noise.{name}"


def _cases() -> dict[str, tuple[object, float, float]]:
    demo = load_lab_config(DEMO).controller
    lab = load_lab_config(LAB).controller
    e = demo.estimator
    fast_start = replace(e, noise=replace(e.noise, startup_samples=10, startup_segments=2))
    return {
        "demo": (fast_start, demo.robot.r, demo.robot.L),
        "demo-fixed-noise": (replace(e, noise=replace(e.noise, mode="fixed")), demo.robot.r, demo.robot.L),
        "lab4": (replace(lab.estimator, noise=replace(lab.estimator.noise, startup_samples=10,
                                                      startup_segments=2)), lab.robot.r, lab.robot.L),
    }


@pytest.mark.parametrize(("case", "n"), [("demo", 3), ("demo-fixed-noise", 5), ("lab4", 4)])
def test_the_numpy_reference_equals_the_compiled_step(case: str, n: int) -> None:
    if est_kernel.load() is None:
        pytest.fail("host/estimation/est_kernel.c did not build (is there a cc?)")
    cfg, r, L = _cases()[case]
    h, sev = cfg.hypothesis, cfg.severity  # type: ignore[attr-defined]
    cfg = replace(cfg, hypothesis=replace(h, recover_samples=min(h.recover_samples, 20)),  # type: ignore[type-var]
                  severity=replace(sev, severe_samples=min(sev.severe_samples, 5)))
    ref = FaultEstimator(n, cfg, r, L, compiled=False)  # type: ignore[arg-type]
    fast = FaultEstimator(n, cfg, r, L)  # type: ignore[arg-type]
    # a kernel refused by its self check means the reference and the kernel disagree: that fails
    assert fast.compiled, f"{case}: the kernel's self check refused it (reference != kernel)"
    steps = 220
    seen_detected = seen_isolated = False
    for k, tick in enumerate(est_kernel._check_inputs(n, steps, 3 + n, r, L)):
        with_r = tick["rin"] if k % 2 else None
        if k % 13 == 6:  # a row said measured with nothing finite in it: not measured this tick
            tick["y"] = tick["y"].copy()
            tick["y"][1 % n, :] = np.nan
        args = [tick["y"], tick["measured"], tick["u"], tick["u"], 0.01 if k % 7 else 0.013, tick["d"],
                tick["d"], 0.98 * tick["u"], 0.98 * tick["d"], with_r]
        for est in (ref, fast):
            est.step(*[a.copy() if isinstance(a, np.ndarray) else a for a in args])
        if k == 150:
            for est in (ref, fast):
                est.restart(1, (0.4, 0.2), 0.05)
        if k == 180:
            for est in (ref, fast):
                est.reset_robot(0)
        _same(ref, fast, f"{case} step {k}")
        seen_detected |= bool(np.any(ref.detected))
        seen_isolated |= bool(np.any(np.asarray(ref.isolated) > 0))
    assert fast._kernel_ticks > steps // 2 and ref._kernel_ticks == 0
    assert seen_detected and seen_isolated  # the run went through the decision rules
    for a, b in zip(ref.diagnoses(), fast.diagnoses(), strict=True):
        for f in fields(a):
            x, y = getattr(a, f.name), getattr(b, f.name)
            assert np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y, f.name
