"""The safety filter on a lossy link: no false alarms on healthy robots, the real fault still found.

Issue 17's blocker: with ``controller.safety.enabled`` and 20 % bursty measurement loss (5-tick
bursts), healthy robots were detected as faulty in 3 of 3 seeds.  The cause was the closed-loop
harness, not the filter: it reported each sample's applied duty as "since the previous report"
(``applied_span`` None), so after a burst of lost samples the robot's LAST duty was claimed for the
whole burst, and a swerve of the filter in a burst's last tick made the healthy-motor twin
re-integrate 20 ticks of (255, 39) (seed 202, robot 3 at 1.34 s: twin 10.33/1.62 rad/s, physics
6.32/5.77).  The harness now reports the span the robot applied the duty over, as
host.runtime.input_gate.AppliedDuty does.  These tests pin the whole chain: the filter acts on
robots whose samples are missing, the twin the EKF predicts with follows the physics' wheel speeds,
and no healthy robot is detected; a partial fault is still detected, isolated and sized.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

import tests.controller.harness as harness
from host.estimation.estimator import RIGHT_WHEEL
from host.team.config import TeamControllerConfig
from host.team.controller import Measurement, TeamController, WheelCommand

BASE = TeamControllerConfig()
ON = replace(BASE, safety=replace(BASE.safety, enabled=True))
DT = 0.01


class _Probe(TeamController):
    """The team controller, recording per tick what the EKF banks predicted with: the sampled
    interval's end time and twin end speeds (B, 2), and the rows the filter changed whose samples
    were missing this tick."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.twin_ends: list[tuple[float, np.ndarray]] = []
        self.swerved_blind = 0  # robot-ticks the filter changed while the robot's samples were lost
        self.swerved = 0

    def tick(self, measurements: Any, dt: float) -> dict[int, WheelCommand]:
        out = super().tick(measurements, dt)
        sampled = self.inputs.sampled()
        if sampled is not None:
            self.twin_ends.append((sampled.t_end, sampled.end.copy()))
        assert self.safety is not None
        for k in self.safety.last.modified:
            self.swerved += 1
            if measurements.get(self.robots[k]) is None:
                self.swerved_blind += 1
        return out


def _fly(monkeypatch: pytest.MonkeyPatch, cfg: TeamControllerConfig, seconds: float, seed: int,
         faults: tuple[harness.Fault, ...] = ()) -> tuple[harness.RunResult, _Probe]:
    made: list[_Probe] = []

    def build(*args: Any, **kwargs: Any) -> _Probe:
        made.append(_Probe(*args, **kwargs))
        return made[-1]

    monkeypatch.setattr(harness, "TeamController", build)
    res = harness.run(cfg, seconds, seed=seed, loss=0.2, burst_ticks=5.0, metrics=False, faults=faults)
    return res, made[0]


def _twin_error(res: harness.RunResult, probe: _Probe, robots: tuple[int, ...]) -> float:
    """Largest |twin end speed − physics wheel speed| (rad/s) over the run: the interval ending at
    t_end holds the duty sent one tick before, which moved the physics to res.states[r][j − 1]
    (the state a sample stamped t_end shows), j = t_end / dt − 1."""
    worst = 0.0
    for t_end, ends in probe.twin_ends:
        i = round(t_end / DT) - 2
        if i < 0:
            continue
        for k, r in enumerate(robots):
            st = res.states[r][i]
            worst = max(worst, abs(float(ends[k, 0]) - st.omega_r), abs(float(ends[k, 1]) - st.omega_l))
    return worst


@pytest.mark.parametrize("seed", (200, 201, 202))
def test_the_filter_on_a_bursty_lossy_link_gives_no_false_alarm(monkeypatch: pytest.MonkeyPatch,
                                                                seed: int) -> None:
    res, probe = _fly(monkeypatch, ON, 60.0, seed)
    # the case of the defect happened: the filter changed duties of robots whose samples were lost
    assert probe.swerved_blind > 0
    assert all(v is None for v in res.detected_at.values()), res.detected_at
    # peaks measured 0.13 / 0.03 / 0.63 (seeds 200-202); the 0.63 is a hard swerve at 40.4 s (six ticks
    # of (255, ~20), no gap), where the twin, which neglects the Coriolis term, is 0.1 rad/s off the
    # physics' left wheel; the detection rule needs 0.9 for 3 samples (with the old reports: 0.999)
    assert all(float(res.p_fault[r][10:].max()) < 0.75 for r in res.p_fault)
    assert all(0.15 < g / 6000 < 0.25 for g in res.gaps.values())  # the link really was lossy
    # what the EKF predicted with followed the emulated wheels (4.18 rad/s off with the old reports)
    assert _twin_error(res, probe, (1, 2, 3, 4)) < 0.3


@pytest.mark.parametrize("seed", (200, 201, 202))
def test_the_filter_on_a_lossy_link_still_finds_the_partial_fault(monkeypatch: pytest.MonkeyPatch,
                                                                  seed: int) -> None:
    res, _ = _fly(monkeypatch, ON, 26.0, seed, faults=(harness.Fault(2, "right", 0.6, 20.0),))
    det = res.detected_at[2]
    assert det is not None and 20.0 <= det <= 20.2
    iso = res.isolated_at[2]
    assert iso is not None and iso[1] == RIGHT_WHEEL and iso[0] - 20.0 <= 0.4
    assert abs(float(res.zeta[2][res.t >= 24.0].mean()) - 0.40) <= 0.05
    assert all(res.detected_at[r] is None for r in (1, 3, 4))


def test_a_report_covers_only_the_span_the_duty_was_applied_over() -> None:
    """The contract the harness now follows, on the controller alone: after a burst of lost samples
    in whose last tick the sent duty jumped, a report of the last duty over its own span leaves the
    burst's earlier intervals on the duties sent; a report without a span ("since the previous
    report") would claim the last duty over the whole burst."""
    def twin_after(span: bool) -> np.ndarray:
        ctl = TeamController([1], BASE)
        ctl.tick({1: Measurement(0.0, 0.0, 0.0, 0.0, 0.0, DT, None, (0.0, 0.0), applied_span=(0.0, DT))},
                 DT)
        for _ in range(9):  # the burst: 9 ticks without samples, the duties sent steady
            ctl.duty[0] = (0.6, 0.55)  # what the controller sent (as _motor_commands sets it)
            ctl.tick({1: None}, DT)
        ctl.duty[0] = (1.0, 0.15)  # then the filter swerves; the next sample reports that duty
        t = ctl.t + DT
        ctl.tick({1: Measurement(math.nan, math.nan, math.nan, 5.0, 5.0, t, None, (1.0, 0.15),
                                 applied_span=(t - DT, t) if span else None)}, DT)
        assert ctl.inputs.window[-1].t_end == pytest.approx(t)
        return np.array([iv.duty[0] for iv in ctl.inputs.window if iv.t_end > 1.5 * DT])  # (10, 2)

    spanned, unspanned = twin_after(True), twin_after(False)
    assert spanned.shape == unspanned.shape == (10, 2)
    # with the span: the burst's nine intervals keep the duty sent, only the last is the swerve
    assert np.array_equal(spanned[:9], np.tile((0.6, 0.55), (9, 1)))
    assert np.array_equal(spanned[9], (1.0, 0.15))
    # without: every interval since the previous report says (1.0, 0.15)
    assert np.array_equal(unspanned, np.tile((1.0, 0.15), (10, 1)))
