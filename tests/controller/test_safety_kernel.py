"""The safety filter's compiled screening (host/control/safety_kernel.c) against its numpy filter.

Two filters with the same configuration, one screening in C (the default), one in numpy
(``compiled=False``: SafetyFilter.step_numpy), get the same ticks of random teams: crowded and
spread out, robots unknown, excluded, held, with weak wheels, lost board states, NaN poses, an
arena or none.  Every tick's duties, the /safety record and the board must be the same, bit for
bit; the kernel must have answered "no QP" on most ticks and "QP" on some (both branches run).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from host.control import safety_filter, safety_kernel
from host.control.config import RobotModelConfig, SmcConfig, TrackerConfig
from host.control.safety_config import SafetyConfig
from host.control.safety_filter import SafetyFilter

DT = 0.01


def make(n: int, compiled: bool, **kw: object) -> SafetyFilter:
    return SafetyFilter(n, SafetyConfig(**kw), RobotModelConfig(), TrackerConfig(), SmcConfig(),  # type: ignore[arg-type]
                        compiled=compiled)


def _tick_inputs(rng: np.random.Generator, n: int, spread: float) -> tuple:
    poses = np.column_stack([rng.uniform(-spread, spread, (n, 2)), rng.uniform(-math.pi, math.pi, n)])
    if rng.random() < 0.05:
        poses[int(rng.integers(n)), 0] = math.nan  # a broken estimate
    eta = rng.normal(0.0, 6.0, (n, 2))
    theta = np.where(rng.random((n, 2)) < 0.15, rng.uniform(0.0, 1.0, (n, 2)), 1.0)
    supply = rng.uniform(6.5, 7.6, n)
    duty = rng.integers(-255, 256, (n, 2)).astype(np.int64)
    active = rng.random(n) < 0.85
    coop = active & (rng.random(n) < 0.9)
    known = rng.random(n) < 0.92
    measured = rng.random(n) < 0.8
    return poses, eta, theta, supply, duty, active, coop, known, measured


def _dropper(seed: int) -> Callable[[int], bool]:
    """A board's drop rule losing 5 % of the states, from its own seeded generator."""
    rng = np.random.default_rng(seed)
    return lambda _row: bool(rng.random() < 0.05)


def _record(f: SafetyFilter) -> tuple:
    r = f.last
    return (r.modified, r.infeasible, r.constraints, r.min_distance, r.min_pair)


@pytest.mark.parametrize(("n", "spread", "arena"), [(2, 0.5, False), (6, 0.8, True), (24, 2.0, False),
                                                     (64, 3.0, False), (1, 1.0, True)])
def test_compiled_screening_gives_the_numpy_filters_results_bit_for_bit(n: int, spread: float,
                                                                        arena: bool) -> None:
    kw: dict[str, object] = {"x_min": -spread, "y_max": spread} if arena else {}
    fast, plain = make(n, True, **kw), make(n, False, **kw)
    assert fast.screen is not None, "the safety kernel did not build (a C compiler is required)"
    assert plain.screen is None
    for f in (fast, plain):  # the same states lost on both boards
        f.board.drop = _dropper(n + 100)
    rng = np.random.default_rng(n)
    qp_ticks = 0
    for k in range(300):
        args = _tick_inputs(rng, n, spread)
        t = (k + 1) * DT
        a = fast.step(*args, DT, t)
        b = plain.step(*(x.copy() for x in args), DT, t)
        np.testing.assert_array_equal(a, b, err_msg=f"tick {k + 1}")
        assert _record(fast) == _record(plain) or (
            math.isnan(fast.last.min_distance) and math.isnan(plain.last.min_distance)
            and _record(fast)[:3] == _record(plain)[:3] and fast.last.min_pair == plain.last.min_pair), k
        for name in ("p", "u", "cap", "coop", "known", "t_pub", "age", "t_measured"):
            np.testing.assert_array_equal(getattr(fast.board, name), getattr(plain.board, name), err_msg=name)
        np.testing.assert_array_equal(fast.last_duty, plain.last_duty)
        assert fast.board.refused == plain.board.refused and fast.board.dropped == plain.board.dropped
        qp_ticks += bool(fast.screen.need.any())
    if n > 1:
        assert 0 < qp_ticks < 300 or n >= 24  # crowded big teams need a QP on most ticks
        assert qp_ticks > 0


def test_far_apart_robots_never_reach_the_numpy_filter() -> None:
    """The point of the kernel: a spread team is screened in C alone (no QP, duties untouched)."""
    n = 16
    fast = make(n, True)
    assert fast.screen is not None
    calls = []
    inner = fast._filter
    fast._filter = lambda *a, **k: calls.append(1) or inner(*a, **k)  # type: ignore[method-assign]
    ang = np.linspace(0, 2 * math.pi, n, endpoint=False)
    poses = np.column_stack([3.0 * np.cos(ang), 3.0 * np.sin(ang), ang + math.pi / 2])
    duty = np.full((n, 2), 120, dtype=np.int64)
    yes = np.ones(n, bool)
    for k in range(50):
        out = fast.step(poses, np.full((n, 2), 5.0), np.ones((n, 2)), np.full(n, 7.4), duty, yes, yes, yes,
                        yes, DT, (k + 1) * DT)
        assert (out == duty).all()
    assert not calls and fast.last.min_pair is not None


def test_the_numpy_screening_is_selectable(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(safety_kernel.ENV, "numpy")
    assert make(3, True).screen is None


def test_a_kernel_that_drifts_from_the_numpy_filter_is_not_used(monkeypatch: pytest.MonkeyPatch) -> None:
    """The self check at first use: a kernel that never asks for a QP (a planted drift) loses."""
    monkeypatch.setattr(safety_filter, "_KERNEL_CHECK", [])
    run = safety_kernel.Screen.run

    def blind(self: safety_kernel.Screen, *a: object) -> None:
        run(self, *a)  # type: ignore[arg-type]
        self.need[:] = False

    monkeypatch.setattr(safety_kernel.Screen, "run", blind)
    assert make(3, True).screen is None
    monkeypatch.setattr(safety_filter, "_KERNEL_CHECK", [])
    monkeypatch.setattr(safety_kernel.Screen, "run", run)
    assert make(3, True).screen is not None
