"""The tick's fast glue (TeamController(glue="fast"), the default) against its plain reference.

The fast glue puts every row's samples into the fusion buffer in one call per tick
(SampleBuffer.add_sample: one call per sample), checks the link of every row in one call and
builds the diagnostics and COMMANDs by map; the plain reference (glue="plain", DAFTC_GLUE=plain)
does it one call per robot and sensor group.  Fed the same hostile arrivals (late within the
horizon, too old, from the future, duplicated, out of order, several per tick, unbounded clock
mappings, NaN parts, pose-only and TELEMETRY-only samples, dead-reckoned poses, a robot whose
reports stop, bad batteries), both must give the same commands, the same estimator and twin state,
the same diagnostics and the same buffer and link counters, bit for bit, every tick.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from host.errors import TeamError
from host.estimation.config import FusionConfig, LinkConfig
from host.estimation.fusion import SampleBuffer
from host.estimation.link import LinkMonitor
from host.team.config import TeamControllerConfig
from host.team.controller import GLUE_ENV, Measurement, TeamController

DT = 0.01
BASE = TeamControllerConfig()
CFG = replace(BASE, estimator=replace(BASE.estimator, fusion=FusionConfig(horizon_ticks=3,
                                                                          pose_delay_s=0.004)))


def hostile_arrivals(ctl: TeamController, n_ticks: int, seed: int) -> list[dict[int, list[Measurement]]]:
    """Per tick, per robot, what arrives (oldest first), drawn from a seeded generator."""
    rng = np.random.default_rng(seed)
    robots = ctl.robots
    start = {r: ctl.estimator.initial_pose[k] for k, r in enumerate(robots)}
    queue: dict[int, dict[int, list[Measurement]]] = {}  # arrival tick -> robot -> samples
    nan = math.nan
    for k in range(1, n_ticks + 1):
        for r in robots:
            x0, y0, phi0 = start[r]
            n = rng.standard_normal(6)
            stamp = (k - 1) * DT
            m = Measurement(x0 + 0.004 * n[0], y0 + 0.004 * n[1], phi0 + 0.01 * n[2], 0.2 * n[3], 0.2 * n[4],
                            stamp, battery_voltage=7.4 + 0.1 * n[5], applied_duty=(0.1, 0.12),
                            gyro_z=0.01 * n[5], pose_stamp=stamp, stamp_uncertainty=0.002)
            u = rng.random()
            if r == robots[-1] and k > n_ticks // 2:  # its reports stop: the twin's input is unknown
                m = replace(m, applied_duty=None)
            if u < 0.05:
                m = replace(m, x=nan)  # no pose
            elif u < 0.10:
                m = replace(m, omega_r=nan, gyro_z=None)  # pose only
            elif u < 0.13:
                m = replace(m, gyro_z=nan)  # a NaN gyro
            elif u < 0.16:
                m = replace(m, stamp_uncertainty=math.inf)  # an unbounded clock mapping
            elif u < 0.19:
                m = replace(m, pose_dead_reckoned=True)
            elif u < 0.21:
                m = replace(m, stamp=stamp + 0.5, pose_stamp=stamp + 0.5)  # from the future
            elif u < 0.23:
                m = replace(m, battery_voltage=-1.0)  # a bad battery reading: ignored
            elif u < 0.25:
                m = replace(m, pose_stamp=stamp - 0.013)  # pose taken earlier than the TELEMETRY
            elif u < 0.27:
                m = replace(m, applied_span=(stamp - 0.02, stamp - 0.005))  # its command expired
            delay = int(rng.choice([0, 0, 0, 1, 2, 3, 6]))  # 6: older than the horizon on arrival
            if rng.random() < 0.05:
                delay = -1  # lost
            if delay >= 0:
                queue.setdefault(k + delay, {}).setdefault(r, []).append(m)
            if rng.random() < 0.04:  # a radio duplicate, one tick later
                queue.setdefault(k + delay + 1, {}).setdefault(r, []).append(m)
    out = []
    for k in range(1, n_ticks + 1):
        got = queue.get(k, {})
        for v in got.values():
            rng.shuffle(v)  # out of order within a tick
        out.append(got)
    return out


def _feed(ctl: TeamController, got: dict[int, list[Measurement]]) -> dict:
    meas: dict[int, Measurement | tuple[Measurement, ...] | None] = {}
    for r in ctl.robots:
        v = got.get(r, [])
        meas[r] = None if not v else v[0] if len(v) == 1 else tuple(v)
    return ctl.tick(meas, DT)


def _state(ctl: TeamController) -> list:
    """Everything the glue touches, as plain values (NaN compares equal through np.testing)."""
    diags = [(r, d.eta_in, d.diagnosis.pose_tuple, d.diagnosis.theta_tuple, d.diagnosis.gap_count,
              d.diagnosis.measured, d.diagnosis.initialised,
              None if d.status is None else (d.status.members, d.status.path_s, d.status.error))
             for r, d in sorted(ctl.diagnostics.items())]
    return [ctl.duty.copy(), ctl.supply.copy(), ctl.poses_now.copy(), ctl.estimator.bank.states().copy(),
            ctl.estimator.sigma.copy(), ctl.inputs.now.copy(), diags,
            [c.as_dict() for c in ctl.buffer.counters], list(ctl.link.gap_count), list(ctl.link.stale_count),
            [list(g) for g in ctl.link.gap_ticks], list(ctl.link.last_stamp), list(ctl._newest_wheels)]


@pytest.mark.parametrize(("n", "agents"), [(4, "auto"), (5, "per-agent"), (9, "auto")])
def test_fast_glue_equals_the_plain_reference_on_hostile_arrivals(n: int, agents: str) -> None:
    robots = list(range(1, n + 1))
    fast = TeamController(robots, CFG, agents=agents)
    plain = TeamController(robots, CFG, agents=agents, glue="plain")
    assert fast.glue == "fast" and plain.glue == "plain"
    arrivals = hostile_arrivals(fast, 160, seed=n)
    for k, got in enumerate(arrivals):
        a, b = _feed(fast, got), _feed(plain, got)
        assert a == b, f"tick {k + 1}: commands differ"
        for x, y in zip(_state(fast), _state(plain), strict=True):
            np.testing.assert_equal(x, y, err_msg=f"tick {k + 1}")
    c = [fast.buffer.counters[i] for i in range(n)]  # the arrivals did reach every counter
    assert sum(x.too_old for x in c) and sum(x.future for x in c) and sum(x.duplicate for x in c)
    assert sum(x.unbounded for x in c) and sum(x.superseded for x in c) + sum(x.stored for x in c)
    assert sum(fast.link.gap_count) and sum(fast.link.stale_count) >= 0


def test_add_sample_stores_what_add_stores_group_by_group() -> None:
    """SampleBuffer.add_sample against SampleBuffer.add on random samples into random slots,
    occupied ones included (duplicates, supersedes, -1/-2 slots, NaN and unbounded parts)."""
    rng = np.random.default_rng(11)
    a, b = SampleBuffer(3, 0.05), SampleBuffer(3, 0.05)
    for _ in range(3000):
        row = int(rng.integers(0, 3))
        slot = int(rng.choice([-2, -1, 5, 6, 7]))
        pslot = int(rng.choice([-1, 5, 6, 7]))
        stamp = float(rng.choice([0.05, 0.06, 0.061, 0.07]))
        ps = float(rng.choice([stamp, 0.058]))
        end, pend = 0.01 * slot, 0.01 * pslot
        unc = float(rng.choice([0.0, 0.01, 0.2, math.inf]))
        wr, wl = float(rng.normal()), float(rng.choice([0.3, math.nan, 0.1]))
        gyro = rng.choice([None, 0.02, math.nan])
        gz = None if gyro is None else float(gyro)
        x, y, phi = (float(v) for v in rng.normal(size=3))
        tel, pose = bool(rng.random() < 0.8), bool(rng.random() < 0.8)
        tel = tel and math.isfinite(wr) and math.isfinite(wl)
        got = a.add_sample(row, stamp, slot, end, unc, wr, wl, gz, ps, pslot, pend, x, y, phi, tel, pose)
        want = False
        if tel:
            want = b.add(row, "wheels", (wr, wl), stamp, slot, end, unc)
            if gz is not None:
                b.add(row, "gyro", (gz,), stamp, slot, end, unc)
        if pose:
            b.add(row, "pose", (x, y, phi), ps, pslot, pend)
        assert got == want
        if rng.random() < 0.02:
            s = int(rng.choice([5, 6, 7]))
            np.testing.assert_equal(a.take(s), b.take(s))
    assert [c.as_dict() for c in a.counters] == [c.as_dict() for c in b.counters]
    for s in (5, 6, 7):
        np.testing.assert_equal(a.take(s), b.take(s))


def test_the_plain_reference_is_selectable(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(GLUE_ENV, "plain")
    assert TeamController([1, 2], CFG).glue == "plain"
    monkeypatch.delenv(GLUE_ENV)
    assert TeamController([1, 2], CFG).glue == "fast"
    with pytest.raises(TeamError, match="glue must be one of"):
        TeamController([1, 2], CFG, glue="quick")


def test_accept_rows_is_accept_row_by_row() -> None:
    """LinkMonitor.accept_rows (the fast glue's one call per tick) against accept per row, with the
    same stamp repeated, stamps going back and stamps older than max_age."""
    rng = np.random.default_rng(4)
    a, b = LinkMonitor(4, LinkConfig(max_age=0.015)), LinkMonitor(4, LinkConfig(max_age=0.015))
    for tick in range(400):
        flags = (rng.random(4) < 0.7).tolist()
        stamp = float(rng.choice([0.01 * tick, 0.01 * (tick - 1), 0.01 * (tick - 3), 0.01 * tick]))
        now = 0.01 * tick
        a.accept_rows(flags, stamp, now, tick)
        for k, f in enumerate(flags):
            b.accept(k, stamp if f else None, now, tick)
    assert a.gap_count == b.gap_count and a.stale_count == b.stale_count and a.last_stamp == b.last_stamp
    assert [list(g) for g in a.gap_ticks] == [list(g) for g in b.gap_ticks]
    assert min(a.stale_count) > 0 and min(a.gap_count) > 0
