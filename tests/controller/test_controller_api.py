"""TeamController's per-tick entry point: inputs, gaps and staleness, command ranges, diagnostics."""

from __future__ import annotations

from dataclasses import replace

import pytest

from host.control.formation import robot_reference
from host.errors import TeamError
from host.estimation.config import LinkConfig
from host.estimation.link import LinkMonitor
from host.team.controller import Measurement, TeamController
from sim_robot.physics import RobotParams, RobotState, step_robot


def meas(t: float) -> Measurement:
    return Measurement(0.0, -1.5, 0.0, 0.0, 0.0, t)


def test_link_monitor_counts_missing_and_stale_samples() -> None:
    mon = LinkMonitor(1, LinkConfig(max_age=0.015))
    assert mon.accept(0, 0.01, 0.01, 1)
    assert not mon.accept(0, None, 0.02, 2)  # nothing arrived
    assert not mon.accept(0, 0.01, 0.03, 3)  # the same sample again
    assert not mon.accept(0, 0.02, 0.04, 4)  # newer than the last used, but 20 ms old
    assert mon.accept(0, 0.045, 0.05, 5)
    assert list(mon.gap_ticks[0]) == [2, 3, 4]
    assert mon.gap_count[0] == 3 and mon.stale_count[0] == 2


def test_tick_returns_integer_commands_and_diagnostics_and_predicts_through_gaps() -> None:
    ctl = TeamController([7, 9])
    dt = 0.01
    params = RobotParams()
    states = {}
    for r in (7, 9):
        ref = robot_reference(ctl.path, 0.0, 1.0, ctl.agents[r].offset())
        states[r] = RobotState(ref.x, ref.y, ref.phi, 0.0, 0.0)
    cmds = {}
    for k in range(1, 60):
        t = k * dt
        m: dict[int, Measurement | None] = {
            r: Measurement(s.x, s.y, s.phi, s.omega_r, s.omega_l, t) for r, s in states.items()}
        if 20 <= k < 30:
            m[9] = None
        if k == 40:
            m[9] = replace(m[9], stamp=t - 0.05)  # a late, stale sample
        cmds = ctl.tick(m, dt)
        for r, c in cmds.items():
            states[r] = step_robot(states[r], c.duty_right / 255, c.duty_left / 255, params, dt)
        for c in cmds.values():
            assert isinstance(c.duty_right, int) and -255 <= c.duty_right <= 255
            assert isinstance(c.duty_left, int) and -255 <= c.duty_left <= 255
    assert set(cmds) == {7, 9} and all(c.enable for c in cmds.values())
    d9 = ctl.diagnostics[9].diagnosis
    assert d9.gap_count == 11 and ctl.diagnostics[7].diagnosis.gap_count == 0
    assert list(ctl.link.gap_ticks[1]) == [*range(20, 30), 40]
    assert d9.probabilities.sum() == pytest.approx(1.0)
    assert ctl.diagnostics[7].status is not None and ctl.diagnostics[7].status.members == (7, 9)
    assert all(ctl.diagnostics[r].diagnosis.p_fault < 0.5 for r in (7, 9))
    assert states[7].omega_r > 1.0  # it did drive


def test_bad_inputs_are_refused() -> None:
    with pytest.raises(TeamError):
        TeamController([1, 1])
    ctl = TeamController([1, 2])
    with pytest.raises(TeamError, match="unknown robot 5"):
        ctl.tick({5: meas(0.01)}, 0.01)


def test_readmit_clears_the_exclusion_and_restarts_the_estimator() -> None:
    ctl = TeamController([1, 2])
    for k in range(1, 4):
        ctl.tick({1: meas(k * 0.01), 2: meas(k * 0.01)}, 0.01)
    ctl.agents[2].excluded = True  # as after a confirmed severe fault
    ctl.readmit(2)
    assert not ctl.agents[2].excluded
    assert not ctl.estimator.initialised[1] and ctl.estimator.initialised[0]
    ctl.tick({1: meas(0.04), 2: meas(0.04)}, 0.01)
    assert ctl.diagnostics[2].diagnosis.initialised
