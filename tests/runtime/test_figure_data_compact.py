"""FigureData.compact (the lists turned into array chunks while records still come in, what the
log writer does once a second) gives exactly the arrays FigureData.finish gives without it."""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
import pytest

from host.plots_data import ConsistencySeries, FigureData
from tests.runtime.test_runlog_figures import Batch, _same, batches  # noqa: F401 (batches: the fixture)


def _fed(records: list[Batch], compact_every: int | None) -> FigureData:
    data = FigureData()
    n = 0
    for batch in copy.deepcopy(records):
        for topic, ns, rec in batch:
            data.add(topic, ns / 1e9, rec)
            n += 1
            if compact_every is not None and n % compact_every == 0:
                data.compact()
    return data.finish()


@pytest.mark.parametrize("every", [1, 7, 100, 2048])
def test_compacting_at_any_point_gives_the_same_arrays(batches: list[Batch], every: int) -> None:  # noqa: F811
    plain, compacted = _fed(batches, None), _fed(batches, every)
    assert plain.robots == compacted.robots == [1, 2, 3, 4]
    assert len(plain.est[1]["t"]) > 10 and len(plain.consistency[1].arrays()[0]) > 10
    _same(vars(compacted), vars(plain))


def _estimate(robot: int, measured: bool, x: float | None) -> dict[str, Any]:
    return {"robot": robot, "measured": measured, "pose": [x, 0.0, 0.0], "p": [1.0, 0.0, 0.0],
            "theta_hat": [0.0, 0.0], "zeta": 0.0, "isolated": None, "excluded": False,
            "reference": None, "wheel_reference": None}


def test_a_robot_stays_started_after_its_rows_were_compacted() -> None:
    """Estimates count from a robot's first measured one on; an unmeasured one after a compaction
    (its lists then empty) still counts, as it does without the compaction."""
    records = [_estimate(1, False, 9.0), _estimate(1, True, 1.0), _estimate(2, False, 9.0),
               "compact", _estimate(1, False, 2.0), _estimate(2, False, 9.0), _estimate(2, True, None)]
    for compact in (False, True):
        data = FigureData()
        for i, rec in enumerate(records):
            if rec == "compact":
                if compact:
                    data.compact()
                continue
            assert isinstance(rec, dict)
            data.add("/estimate", 0.01 * i, rec)
        data.finish()
        assert data.est[1]["x"].tolist() == [1.0, 2.0]
        assert len(data.est[2]["t"]) == 1 and math.isnan(data.est[2]["x"][0])


def test_ragged_consistency_rows_pad_the_same_across_chunks() -> None:
    """Innovation and R rows of different lengths (and None values) in different chunks: every chunk
    is padded with NaN to the longest row of all, as the plain row loop pads them."""
    rows = [([1.0, 2.0, 3.0], [0.1], [1e-4], 1), ([1.0, None, 3.0, 4.0], [0.1, 0.2, 0.3], [1e-4, 2e-4], 3),
            ([5.0], [], [], 0), ([1.0, 2.0], [0.5, -0.0, None, 0.25, 1.0], [1.0, 2.0, 3.0, 4.0, 5.0], 5)]

    def series(compact_after: set[int]) -> ConsistencySeries:
        s = ConsistencySeries()
        for i, (nis, inn, r, dof) in enumerate(rows * 3):
            s.t.append(0.01 * i)
            s.nis.append([math.nan if v is None else v for v in nis])
            s.innovation.append([math.nan if v is None else v for v in inn])
            s.r.append(r)
            s.dof.append(dof)
            if i in compact_after:
                s.compact()
        return s

    plain = series(set()).arrays()
    for cuts in ({0}, {1, 2}, {3, 7, 8}, set(range(12))):
        got = series(cuts).arrays()
        assert got[2].shape == plain[2].shape == (12, 1, 5) and got[4].shape == (12, 5)
        for a, b in zip(got, plain, strict=True):
            assert a.dtype == b.dtype and a.tobytes() == b.tobytes()
    assert np.isnan(plain[2][2, 0]).all() and plain[1].shape == (12, 3)
