"""DelayedInputs.report_rows: the applied-duty reports of several samples at once, as report() each."""

from __future__ import annotations

import numpy as np

from host.control.config import MotorModelConfig
from host.control.dynamics import WheelDynamics
from host.control.motor_model import HealthyMotorTwin
from host.estimation.latency import DelayedInputs
from host.team.config import TeamControllerConfig


def _inputs() -> DelayedInputs:
    cfg = TeamControllerConfig()
    twin = HealthyMotorTwin(3, MotorModelConfig(), WheelDynamics.from_config(cfg.robot))
    d = DelayedInputs(twin, 3, 2, 6)
    for k in range(1, 9):
        d.push(np.full((3, 2), 0.1 * k), 0.01, None, k, 0.01 * k)
    return d


def _state(d: DelayedInputs) -> list[list[list[float]]]:
    return [iv.duty.tolist() + iv.end.tolist() for iv in d.window]


def test_report_rows_is_report_per_sample_in_order() -> None:
    a, b = _inputs(), _inputs()
    rows = [0, 2, 0, 1]
    duties = np.array([[0.5, -0.5], [0.2, 0.3], [0.7, 0.7], [0.0, 0.1]])
    stamps = [0.05, 0.06, 0.07, 0.075]
    spans = [None, (0.03, 0.05), None, None]
    for r, du, st, sp in zip(rows, duties.tolist(), stamps, spans, strict=True):
        a.report(r, (du[0], du[1]), st, sp)
    b.report_rows(np.array(rows), duties, np.array(stamps), spans)
    assert a._reports == b._reports
    assert a.apply_reports() and b.apply_reports()
    assert _state(a) == _state(b)
    # and they changed what the robots say they applied
    assert _state(a) != _state(_inputs())


def test_report_rows_without_spans_and_stale_or_future_stamps() -> None:
    a, b = _inputs(), _inputs()
    rows = [1, 1, 2]
    duties = np.array([[0.3, 0.3], [0.9, 0.9], [0.4, 0.4]])
    stamps = [0.08, 0.02, 5.0]  # the second is older than the first (ignored), the third in the future
    for r, du, st in zip(rows, duties.tolist(), stamps, strict=True):
        a.report(r, (du[0], du[1]), st)
    b.report_rows(rows, duties, stamps)
    assert a.apply_reports() == b.apply_reports()
    assert _state(a) == _state(b)
