"""The fusion horizon: each sample is fused at its own time, whenever and in whatever order it arrives.

A reference controller gets every sample in the tick it was taken; the others get the very same
samples late (within the horizon), shuffled, duplicated, or too late.  Within the horizon the
estimator's outputs must be bit-identical to the reference (the sample time decides, not the
arrival); a too-old sample must be counted and dropped, never fused as current.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from host.estimation.config import FusionConfig
from host.estimation.fusion import SampleBuffer
from host.team.config import TeamControllerConfig
from host.team.controller import Measurement, TeamController

DT = 0.01
BASE = TeamControllerConfig()
CFG = replace(BASE, estimator=replace(BASE.estimator, fusion=FusionConfig(horizon_ticks=4)))


def samples(n_ticks: int, seed: int = 3) -> list[Measurement]:
    """One robot's samples, tick k's taken at k·DT, with pose, wheels and gyro (robot 1 near the
    start pose of its formation slot; the values are noise: these tests compare paths, not fits)."""
    rng = np.random.default_rng(seed)
    ctl = TeamController([1], CFG)
    x0, y0, phi0 = ctl.estimator.initial_pose[0]
    out = []
    for k in range(1, n_ticks + 1):
        n = rng.standard_normal(6)
        out.append(Measurement(x0 + 0.005 * n[0], y0 + 0.005 * n[1], phi0 + 0.01 * n[2], 0.1 * n[3],
                               0.1 * n[4], k * DT, gyro_z=0.003 + 0.001 * n[5], stamp_uncertainty=0.01))
    return out


def run(arrivals: list[list[Measurement]], cfg: TeamControllerConfig = CFG) -> tuple[TeamController, list]:
    """Feed arrivals[k] (what arrived in tick k + 1, in arrival order) and record the outputs.

    The agent's control law is replaced by a fixed duty schedule: control reacts to the newest
    arrival (as it should), and these tests compare the estimation path alone, with the same inputs.
    """
    ctl = TeamController([1], cfg, agents="per-agent")
    agent = ctl._agent_rows[0]
    steps = iter(range(10**6))

    def fixed_duties(*_args: object) -> tuple[float, float, bool]:
        k = next(steps)
        return (60 + (k * 7) % 50) / 255, (55 + (k * 3) % 40) / 255, True

    agent.control = fixed_duties  # type: ignore[method-assign]
    out = []
    for batch in arrivals:
        ctl.tick({1: tuple(batch) if len(batch) > 1 else batch[0] if batch else None}, DT)
        e = ctl.estimator
        out.append((e.sigma.copy(), e.bank.states().copy(), e.nis.copy()))
    return ctl, out


def split(m: Measurement) -> tuple[Measurement, Measurement]:
    """The TELEMETRY part and the pose part of a sample as two Measurements (they may arrive apart)."""
    nan = math.nan
    tel = replace(m, x=nan, y=nan, phi=nan)
    pose = Measurement(m.x, m.y, m.phi, nan, nan, m.stamp, pose_stamp=m.stamp)
    return tel, pose


def same(a: list, b: list) -> None:
    for k, (x, y) in enumerate(zip(a, b, strict=True)):
        for u, v in zip(x, y, strict=True):
            np.testing.assert_array_equal(np.asarray(u), np.asarray(v), err_msg=f"tick {k + 1}")


def test_late_samples_within_the_horizon_give_the_same_estimates_as_on_time_ones() -> None:
    s = samples(120)
    _, ref = run([[m] for m in s])
    # every part of every sample (pose, telemetry) delivered 0..4 ticks late (the horizon is 4), the
    # delays drawn at random, so they arrive out of order and several in one tick
    rng = np.random.default_rng(5)
    arrivals: list[list[Measurement]] = [[] for _ in range(len(s) + 8)]
    for k, m in enumerate(s):
        for part in split(m):
            arrivals[k + int(rng.integers(0, 5))].append(part)
    rng.shuffle(arrivals[50])  # and within a tick in any order
    ctl, late = run(arrivals)
    c = ctl.buffer.counters[0]
    assert c.too_old == 0 and c.future == 0 and c.duplicate == 0
    # compare the estimator's outputs once the late run has caught up: same sample, same time
    same(ref[:100], late[:100])


def test_out_of_order_arrival_is_fused_at_the_right_time() -> None:
    s = samples(60)
    _, ref = run([[m] for m in s])
    arrivals: list[list[Measurement]] = [[]] + [[m] for m in s]  # everything one tick late ...
    arrivals[21], arrivals[22] = [s[21]], [s[20]]  # ... but tick 21's sample overtakes tick 20's
    ctl, got = run(arrivals)
    assert ctl.buffer.counters[0].too_old == 0
    assert ctl.buffer.counters[0].stored == 3 * 60  # pose, wheels and gyro of every sample
    same(ref[:55], got[:55])


def test_duplicates_are_counted_and_change_nothing() -> None:
    s = samples(60)
    _, ref = run([[m] for m in s])
    arrivals = [[m] for m in s]
    arrivals[31] = [s[30]]  # tick 30's sample again (a radio duplicate), tick 31's never comes
    ctl, got = run(arrivals)
    assert ctl.buffer.counters[0].duplicate >= 1
    same(ref[:30], got[:30])


def test_a_sample_older_than_the_horizon_is_counted_and_never_fused_as_current() -> None:
    s = samples(60)
    arrivals = [[m] for m in s]
    arrivals[40] = [s[34]]  # 6 ticks old on arrival, the horizon is 4; tick 40's own is lost
    ctl, got = run(arrivals)
    assert ctl.buffer.counters[0].too_old == 3  # its pose, wheels and gyro
    # that slot is a gap for the estimator: it predicted through it
    gaps = list(ctl.link.gap_ticks[0])
    assert 41 in gaps and 35 not in gaps
    # and a plain loss of tick 40's sample gives the very same estimates
    lost = [[m] for m in s]
    lost[40] = []
    _, ref = run(lost)
    same(ref, got)


def test_a_sample_from_the_future_is_dropped() -> None:
    s = samples(20)
    arrivals = [[m] for m in s]
    arrivals[10] = [replace(s[10], stamp=s[10].stamp + 0.5)]
    ctl, _ = run(arrivals)
    assert ctl.buffer.counters[0].future == 3  # counted per sensor group: pose, wheels, gyro


def test_an_unbounded_clock_mapping_is_not_fused() -> None:
    s = samples(20)
    arrivals = [[replace(m, stamp_uncertainty=math.inf)] if k == 10 else [m] for k, m in enumerate(s)]
    ctl, _ = run(arrivals)
    assert ctl.buffer.counters[0].unbounded == 2  # counted per sensor group: the wheels and the gyro


def test_slot_of_picks_the_nearest_interval_end() -> None:
    buf = SampleBuffer(1, 0.05)
    ends = [(7, 0.07), (8, 0.08), (9, 0.09)]
    assert buf.slot_of(0.0749, ends, 0.09, DT) == 7
    assert buf.slot_of(0.0751, ends, 0.09, DT) == 8
    assert buf.slot_of(0.064, ends, 0.09, DT) == -1  # before the horizon's interval
    assert buf.slot_of(0.0951, ends, 0.09, DT) == -2  # after now


@pytest.mark.parametrize("horizon", [0, 2])
def test_the_paper_pose_only_bank_runs_on_the_same_path(horizon: int) -> None:
    ekf = replace(BASE.estimator.ekf, measure_wheel_speeds=False, measure_gyro=False)
    est = replace(BASE.estimator, ekf=ekf, fusion=FusionConfig(horizon_ticks=horizon))
    cfg = replace(BASE, estimator=est)
    s = samples(30)
    ctl, got = run([[m] for m in s], cfg)
    assert ctl.estimator.dof.max() == 3  # only the pose was fused
    assert all(np.isfinite(x[0]).all() for x in got)
