"""TeamController rules that a 30-mutant sample of host/team's mutation run found unpinned (issue 20).

* The battery voltage a robot reports reaches the inverse motor model: the first valid value sets the
  robot's supply, later ones are low-passed towards it, a missing or non-positive one keeps it; the
  fast glue and the plain reference agree on it row by row, and a robot at a lower voltage gets a
  larger duty for the same state (the drive gain is k_t V / r_a).
* ``poses_now`` is a (B, 3) array from construction (a caller may read it before the first tick).
"""

from __future__ import annotations

import numpy as np
import pytest

from host.team.controller import Measurement, TeamController

DT = 0.01


def _meas(t: float, volts: dict[int, float | None], robots: list[int], ctl: TeamController
          ) -> dict[int, Measurement | None]:
    out: dict[int, Measurement | None] = {}
    for r in robots:
        x, y, phi = ctl.estimator.initial_pose[ctl.index[r]]
        out[r] = Measurement(float(x), float(y), float(phi), 1.0, 1.0, t, volts.get(r), gyro_z=None)
    return out


@pytest.mark.parametrize("glue", ["fast", "plain"])
def test_the_reported_battery_voltage_is_low_passed_into_the_supply(glue: str) -> None:
    robots = [1, 2, 3]
    ctl = TeamController(robots, glue=glue)
    nominal = ctl.cfg.robot.motor.v_supply
    assert ctl.supply.tolist() == [nominal] * 3
    ctl.tick(_meas(DT, {1: 5.0, 2: None, 3: -1.0}, robots, ctl), DT)
    assert ctl.supply.tolist() == [5.0, nominal, nominal]  # the first valid value sets it
    ctl.tick(_meas(2 * DT, {1: 7.0, 2: 6.5, 3: 0.0}, robots, ctl), DT)
    s1, s2, s3 = ctl.supply.tolist()
    assert 5.0 < s1 < 7.0 and s1 != pytest.approx(6.0, abs=1e-3)  # low-passed, not replaced
    assert s2 == 6.5 and s3 == nominal
    before = ctl.supply.copy()
    ctl.tick(_meas(3 * DT, {}, robots, ctl), DT)  # no voltage at all: kept
    assert np.array_equal(ctl.supply, before)


def test_both_glues_filter_the_battery_alike_and_a_lower_voltage_needs_more_duty() -> None:
    robots = [1, 2]
    fast, plain = TeamController(robots, glue="fast"), TeamController(robots, glue="plain")
    for k in range(1, 30):
        volts = {1: 5.0 + 0.03 * k, 2: None if k % 4 else 7.0 - 0.02 * k}
        a = fast.tick(_meas(k * DT, volts, robots, fast), DT)
        b = plain.tick(_meas(k * DT, volts, robots, plain), DT)
        assert a == b, k
        assert np.array_equal(fast.supply, plain.supply), k
    low, high = TeamController([1], glue="fast"), TeamController([1], glue="fast")
    for k in range(1, 21):
        dl = low.tick(_meas(k * DT, {1: 4.5}, [1], low), DT)[1]
        dh = high.tick(_meas(k * DT, {1: 7.5}, [1], high), DT)[1]
    assert low.supply[0] == 4.5 and high.supply[0] == 7.5
    assert abs(dl.duty_right) > abs(dh.duty_right) and abs(dl.duty_left) > abs(dh.duty_left)


def test_poses_now_is_an_array_before_the_first_tick() -> None:
    ctl = TeamController([4, 7, 9])
    assert isinstance(ctl.poses_now, np.ndarray) and ctl.poses_now.shape == (3, 3)
    assert not np.any(ctl.poses_now)
