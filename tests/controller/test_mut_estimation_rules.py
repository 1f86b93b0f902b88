"""Estimator bookkeeping that a 24-mutant sample of host/estimation's mutation run found unpinned
(bench/mutation.py, issue 20): the link monitor's per-robot ``accept`` (no test of the module ran it;
the controller uses ``accept_rows``) and its stale count, and NoiseAdapter.reset clearing the
counters it claims to clear (a reset robot must not keep an ``invalid`` count of 1).
"""

from __future__ import annotations

import numpy as np
import pytest

from host.errors import EstimatorError
from host.estimation.config import LinkConfig
from host.estimation.link import LinkMonitor
from host.estimation.noise import NoiseAdapter, NoiseConfig

R0 = np.array([0.005**2, 0.005**2, 0.01**2, 0.1**2, 0.1**2])


def test_accept_and_accept_rows_keep_the_same_books() -> None:
    cfg = LinkConfig(max_age=0.015)
    one, rows = LinkMonitor(3, cfg), LinkMonitor(3, cfg)
    script = [  # (tick, now, stamp, arrived per robot)
        (1, 0.01, 0.01, [True, True, False]),
        (2, 0.02, 0.01, [True, False, True]),  # robot 0: the same stamp again -> stale
        (3, 0.03, 0.03, [True, True, True]),
        (4, 0.06, 0.04, [True, False, False]),  # 0.04 < 0.06 - 0.015: too old -> stale
        (5, 0.07, 0.07, [False, True, True]),
    ]
    for tick, now, stamp, arrived in script:
        got = [one.accept(k, stamp if a else None, now, tick) for k, a in enumerate(arrived)]
        rows.accept_rows(arrived, stamp, now, tick)
        assert (one.last_stamp, one.gap_count, one.stale_count) == (rows.last_stamp, rows.gap_count,
                                                                    rows.stale_count), tick
        assert [list(d) for d in one.gap_ticks] == [list(d) for d in rows.gap_ticks], tick
        if tick == 2:
            assert got == [False, False, True]
        if tick == 4:
            assert got == [False, False, False]
    assert one.stale_count == [2, 0, 0]
    assert one.gap_count == [3, 2, 2]
    assert list(one.gap_ticks[0]) == [2, 4, 5] and one.last_stamp == [0.03, 0.07, 0.07]


def test_reset_clears_the_counters_and_a_single_row_is_accepted() -> None:
    ad = NoiseAdapter(2, R0, NoiseConfig(mode="adaptive"))
    rows = np.array([0, 1])
    innov = np.full((2, R0.size), 1e3)  # absurd innovations: gated or invalid
    innov[0, 0] = np.inf
    hph = np.full((2, R0.size), 1e-6)
    ok = np.ones((2, R0.size), dtype=bool)
    for _ in range(5):
        ad.observe(rows, innov, hph, ok)
    assert ad.invalid[0].sum() > 0 or ad.gated[0].sum() > 0
    ad.reset(np.array([0]))  # one row: not a duplicate
    assert not ad.invalid[0].any() and not ad.gated[0].any() and not ad.samples[0].any()
    assert np.all(np.isnan(ad.nis[0]))
    with pytest.raises(EstimatorError, match=r"NoiseAdapter\.reset: duplicate robot indices \[1, 1\]"):
        ad.reset(np.array([1, 1]))
    with pytest.raises(EstimatorError, match=r"NoiseAdapter\.freeze: robot index out of range 0\.\.1: \[2\]"):
        ad.freeze(np.array([2]))
