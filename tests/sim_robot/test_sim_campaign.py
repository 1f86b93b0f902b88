"""sim_robot.campaign: a campaign is a pure function of its seed, with every kind in range."""

from __future__ import annotations

import math
from collections import Counter

import pytest

from sim_robot import campaign as cp
from sim_robot.errors import ParameterError
from sim_robot.scenario import parse_scenario


def test_same_seed_same_campaign_other_seed_other_campaign() -> None:
    a = cp.generate_campaign(3, 12, 6)
    assert a == cp.generate_campaign(3, 12, 6)
    assert [cp.scenario_yaml(s) for s in a] == [cp.scenario_yaml(s) for s in cp.generate_campaign(3, 12, 6)]
    b = cp.generate_campaign(4, 12, 6)
    assert [s.fault for s in a] != [s.fault for s in b]
    assert len({s.seed for s in a}) == len(a)  # every mission its own emulator seed


def test_faulty_first_then_fault_free_with_indices() -> None:
    runs = cp.generate_campaign(1, 5, 3)
    assert [r.index for r in runs] == list(range(8))
    assert all(r.fault is not None and r.perturbation is None for r in runs[:5])
    assert all(r.fault is None and r.perturbation is not None for r in runs[5:])
    assert all(r.kind == "free" and r.duration_s == cp.FAULT_FREE_DURATION_S for r in runs[5:])


@pytest.mark.parametrize("n", [4, 10, 50])
def test_every_kind_in_its_share(n: int) -> None:
    kinds = Counter(r.kind for r in cp.generate_campaign(9, n, 0))
    assert set(kinds) == set(cp.FAULT_KINDS)
    assert sum(kinds.values()) == n
    for kind, share in cp.FAULT_MIX:
        assert abs(kinds[kind] - share * n) <= 1.0  # within one of the exact share
    if n == 50:
        assert kinds == {"abrupt": 25, "ramp": 10, "dead": 8, "stuck": 7} or kinds == {
            "abrupt": 25, "ramp": 10, "dead": 7, "stuck": 8}


def test_kind_order_is_shuffled() -> None:
    kinds = [r.kind for r in cp.generate_campaign(5, 40, 0)]
    assert kinds != sorted(kinds, key=cp.FAULT_KINDS.index)


def test_ranges_are_respected() -> None:
    runs = cp.generate_campaign(2, 200, 100, perturb_faulty=True)
    robots = {r for r, _ in cp.TEAM}
    for r in runs:
        if r.fault is not None:
            f = r.fault
            assert f.robot in robots and f.wheel in ("right", "left")
            assert cp.ONSET_RANGE_S[0] <= f.onset_s <= cp.ONSET_RANGE_S[1]
            if f.kind in ("abrupt", "ramp"):
                assert cp.ZETA_RANGE[0] <= f.zeta <= cp.ZETA_RANGE[1]
            assert (f.ramp_s > 0) == (f.kind == "ramp")
            if f.kind == "ramp":
                assert cp.RAMP_RANGE_S[0] <= f.ramp_s <= cp.RAMP_RANGE_S[1]
            assert f.zeta == (1.0 if f.kind == "dead" else f.zeta)
            if f.kind == "stuck":
                assert -1.0 <= f.duty <= 1.0
            want = min(cp.MAX_DURATION_S, f.complete_s + cp.AFTER_FAULT_S)
            assert r.duration_s == pytest.approx(want, abs=0.01)
            assert r.duration_s > f.complete_s  # the fault completes inside the mission
        p = r.perturbation
        assert p is not None
        lo, hi = cp.NOISE_FACTOR_RANGE
        for factor in (p.pose_factor, p.encoder_factor, *p.imu_factors):
            assert lo <= factor <= hi
        assert len(p.imu_factors) == len(p.links) == len(cp.TEAM)
        assert 360 <= p.ticks_per_rev <= 2880
        for link in p.links:
            assert 0.0 <= link.burst_fraction <= link.mean_loss <= cp.MAX_MEAN_LOSS
            assert 0.0 <= link.good_loss <= cp.MAX_MEAN_LOSS
            long_run = (1 - link.burst_fraction) * link.good_loss + link.burst_fraction * 1.0
            assert long_run == pytest.approx(link.mean_loss)
        assert cp.JITTER_MAX_MS_RANGE[0] <= p.jitter_max_ms <= cp.JITTER_MAX_MS_RANGE[1]
        assert cp.JITTER_FRACTION_RANGE[0] <= p.jitter_fraction <= cp.JITTER_FRACTION_RANGE[1]
    # the draws cover their ranges (not stuck at one value)
    onsets = [r.fault.onset_s for r in runs if r.fault is not None]
    assert min(onsets) < 7 and max(onsets) > 23
    factors = [r.perturbation.pose_factor for r in runs if r.perturbation is not None]
    assert min(factors) < 0.7 and max(factors) > 3.0
    assert sum(f < 1 for f in factors) > 0.2 * len(factors)  # log-uniform: a third below nominal


def test_scenarios_parse_and_carry_the_drawn_values() -> None:
    for spec in cp.generate_campaign(6, 8, 4):
        s = parse_scenario(cp.scenario_yaml(spec), f"mission {spec.index}")
        assert s.seed == spec.seed and s.duration == spec.duration_s
        assert [r.address for r in s.robots] == [r for r, _ in cp.TEAM]
        f = spec.fault
        if f is None:
            assert s.faults.faults == ()
            p = spec.perturbation
            assert p is not None and s.arrival_jitter is not None
            assert s.arrival_jitter.max_ms == pytest.approx(p.jitter_max_ms)
            for i, robot in enumerate(s.robots):
                assert robot.sensors.imu.gyro_noise == pytest.approx(cp.NOMINAL_GYRO * p.imu_factors[i])
                assert robot.sensors.pose.noise_xy == pytest.approx(cp.NOMINAL_POSE_XY * p.pose_factor)
                assert robot.sensors.encoders.ticks_per_rev == p.ticks_per_rev
                assert robot.link.mean_attempt_loss == pytest.approx(p.links[i].mean_loss)
            continue
        assert s.arrival_jitter is None
        (fault,) = s.faults.faults
        assert (fault.robot, fault.wheel, fault.start) == (f.robot, f.wheel, f.onset_s)
        theta_r, theta_l = s.faults.effectiveness(f.robot, f.complete_s + 1.0)
        theta = theta_r if f.wheel == "right" else theta_l
        if f.kind == "stuck":
            assert fault.kind == "stuck" and fault.duty == f.duty and theta == 1.0
        else:
            assert theta == pytest.approx(1.0 - f.zeta)  # dead: zeta 1
        if f.kind == "ramp":
            mid = s.faults.effectiveness(f.robot, f.onset_s + f.ramp_s / 2)
            assert min(mid) == pytest.approx(1.0 - f.zeta / 2)


def test_bad_counts_and_seeds_are_refused() -> None:
    with pytest.raises(ParameterError):
        cp.generate_campaign(1, -1, 3)
    with pytest.raises(ParameterError):
        cp.generate_campaign(-1, 1, 3)
    assert cp.generate_campaign(1, 0, 0) == []


def test_describe_names_the_fault() -> None:
    runs = cp.generate_campaign(8, 8, 1)
    for r in runs:
        text = cp.describe(r)
        if r.fault is not None:
            assert f"robot {r.fault.robot} {r.fault.wheel}" in text
        else:
            assert text.startswith("fault-free") and "jitter" in text
    assert math.isfinite(runs[0].duration_s)


def test_spec_round_trips_through_json() -> None:
    import dataclasses
    import json

    for spec in cp.generate_campaign(4, 6, 3, perturb_faulty=True):
        back = cp.spec_from_dict(json.loads(json.dumps(dataclasses.asdict(spec))))
        assert back == spec
