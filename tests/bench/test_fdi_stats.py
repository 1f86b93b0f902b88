"""bench/fdi_stats.py: the campaign's figures from hand-made mission results."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from bench.fdi_stats import (
    RobotTrace,
    RunResult,
    check_targets,
    detection_latency_ms,
    false_alarms,
    healthy_robot_seconds,
    isolation_correct,
    percentile,
    result_from_dict,
    summarise,
    zeta_error,
    zeta_estimate,
)
from sim_robot.campaign import FaultSpec, RunSpec

ROBOTS = (1, 2, 3, 4)


def spec(index: int, kind: str = "abrupt", robot: int = 2, wheel: str = "right", onset: float = 10.0,
         zeta: float = 0.4, duration: float = 20.0) -> RunSpec:
    fault = None if kind == "free" else FaultSpec(robot, wheel, kind, onset, 1.0 if kind == "dead" else zeta,
                                                  ramp_s=3.0 if kind == "ramp" else 0.0)
    return RunSpec(index, seed=index, duration_s=duration, fault=fault)


def result(index: int, kind: str = "abrupt", duration: float = 20.0, **robots: RobotTrace) -> RunResult:
    traces = {r: RobotTrace(r) for r in ROBOTS}
    for name, tr in robots.items():
        traces[int(name[1:])] = tr
    return RunResult(index, kind, ok=True, duration_s=duration, robots=traces)


@given(st.lists(st.floats(-1e6, 1e6), min_size=1, max_size=40), st.floats(0, 100))
def test_percentile_matches_numpy_on_finite_values(xs: list[float], q: float) -> None:
    assert percentile(xs, q) == pytest.approx(float(np.percentile(xs, q)), rel=1e-9, abs=1e-6)


def test_percentile_with_missed_values() -> None:
    xs = [10.0, 20.0, 30.0, math.inf]
    assert percentile(xs, 0) == 10.0
    assert percentile(xs, 50) == 25.0  # between 20 and 30, the missed one not touched
    assert percentile(xs, 95) == math.inf  # interpolates toward the missed one
    assert percentile([5.0, math.inf], 0) == 5.0
    assert percentile([math.inf], 50) == math.inf
    with pytest.raises(ValueError):
        percentile([], 50)
    with pytest.raises(ValueError):
        percentile([1.0], 101)


def test_detection_latency_is_the_first_edge_at_or_after_onset() -> None:
    s = spec(0, onset=10.0)
    early_then_real = result(0, r2=RobotTrace(2, detections=[4.0, 10.04]))
    assert detection_latency_ms(s, early_then_real) == pytest.approx(40.0)
    assert detection_latency_ms(s, result(0, r2=RobotTrace(2, detections=[10.0]))) == 0.0
    assert detection_latency_ms(s, result(0)) == math.inf  # never detected: missed
    # a detection on another robot is not the faulty robot's detection
    assert detection_latency_ms(s, result(0, r3=RobotTrace(3, detections=[10.02]))) == math.inf
    with pytest.raises(ValueError):
        detection_latency_ms(spec(1, "free"), result(1, "free"))


def test_isolation_needs_the_first_isolation_after_onset_to_be_right() -> None:
    s = spec(0, robot=2, wheel="left")
    assert isolation_correct(s, result(0, r2=RobotTrace(2, isolations=[(10.1, "left")])))
    assert not isolation_correct(s, result(0, r2=RobotTrace(2, isolations=[(10.1, "right"), (10.5, "left")])))
    assert not isolation_correct(s, result(0))  # never isolated
    wrong_robot_first = result(0, r2=RobotTrace(2, isolations=[(10.3, "left")]),
                               r4=RobotTrace(4, isolations=[(10.2, "right")]))
    assert not isolation_correct(s, wrong_robot_first)
    before_onset_elsewhere = result(0, r2=RobotTrace(2, isolations=[(10.3, "left")]),
                                    r4=RobotTrace(4, isolations=[(3.0, "right")]))
    assert isolation_correct(s, before_onset_elsewhere)  # a false alarm, counted there, not here


def test_zeta_error_and_estimate() -> None:
    s = spec(0, zeta=0.4)
    assert zeta_error(s, result(0, r2=RobotTrace(2, zeta_hat=0.43))) == pytest.approx(0.03)
    assert zeta_error(s, result(0)) == pytest.approx(0.4)  # never isolated: zeta_hat 0
    assert zeta_error(spec(1, "dead"), result(1, "dead", r2=RobotTrace(2, zeta_hat=0.93))) is None
    assert zeta_estimate(spec(1, "dead"), result(1, "dead", r2=RobotTrace(2, zeta_hat=0.93))) == 0.93
    assert zeta_error(spec(2, "ramp", zeta=0.6), result(2, "ramp", r2=RobotTrace(2, zeta_hat=0.5))) == (
        pytest.approx(0.1))


def test_false_alarms_count_every_edge_on_a_healthy_robot() -> None:
    s = spec(0, robot=2, onset=10.0)
    r = result(0, r1=RobotTrace(1, detections=[3.0, 15.0]), r2=RobotTrace(2, detections=[2.0, 10.03]))
    assert false_alarms(s, r) == [(1, 3.0), (1, 15.0), (2, 2.0)]
    free = result(1, "free", r4=RobotTrace(4, detections=[0.4]))
    assert false_alarms(spec(1, "free"), free) == [(4, 0.4)]
    assert false_alarms(spec(2, "free"), result(2, "free")) == []
    assert healthy_robot_seconds(s, r) == pytest.approx(3 * 20.0 + 10.0)
    assert healthy_robot_seconds(spec(1, "free"), free) == pytest.approx(4 * 20.0)


def _tr(detected: float, isolated: str, zeta_hat: float) -> RobotTrace:
    return RobotTrace(2, detections=[detected], isolations=[(detected + 0.04, isolated)], zeta_hat=zeta_hat)


def test_summarise_hand_made_campaign() -> None:
    pairs = [
        (spec(0, zeta=0.4), result(0, r2=_tr(10.04, "right", 0.41))),
        (spec(1, zeta=0.3, wheel="left"), result(1, r2=_tr(10.06, "right", 0.0))),
        (spec(2, zeta=0.21), result(2, r2=_tr(10.5, "right", 0.2))),  # abrupt but below 0.25
        (spec(3, "dead"), result(3, "dead", r2=_tr(10.03, "right", 0.97))),
        (spec(4, "free"), result(4, "free", r3=RobotTrace(3, detections=[1.0, 2.0]))),
        (spec(5, "free"), result(5, "free")),
        (spec(6, "free"), RunResult(6, "free", ok=False, error="boom")),
    ]
    f = summarise(pairs)
    assert f["faulty_runs"] == 4 and f["fault_free_runs"] == 2 and f["abrupt_strict_runs"] == 2
    assert f["failed_runs"] == [{"index": 6, "kind": "free", "error": "boom"}]
    assert f["detection_latency_ms"]["p50"] == pytest.approx(50.0)  # 40 and 60 ms
    assert f["detection_latency_ms"]["p95"] == pytest.approx(59.0)
    assert f["isolation_accuracy"] == 0.5  # mission 1 isolated the wrong wheel
    assert f["isolation_accuracy_all"] == 0.75
    assert f["zeta_error"]["p50"] == pytest.approx(np.percentile([0.01, 0.3, 0.01], 50))
    assert f["dead_motor_zeta_hat"] == {"min": 0.97, "p50": 0.97, "runs": 1}
    fa = f["false_alarms"]
    assert (fa["fault_free_runs"], fa["faulty_runs"], fa["total"]) == (2, 0, 2)
    assert fa["fault_free_runs_with_alarm"] == 1
    assert fa["healthy_robot_hours"] == pytest.approx((4 * (3 * 20 + 10) + 2 * 80) / 3600)
    assert f["per_kind"]["abrupt"]["runs"] == 3 and f["per_kind"]["dead"]["zeta_error"] is None
    targets = {t["figure"]: t["met"] for t in check_targets(f)}
    assert targets["detection_latency_ms.p50"] and targets["detection_latency_ms.p95"]
    assert not targets["isolation_accuracy"]
    assert targets["dead_motor_zeta_hat.min"]
    assert not targets["false_alarms.fault_free_runs"]


def test_missed_detection_fails_the_percentile_target() -> None:
    pairs = [(spec(i), result(i, r2=RobotTrace(2, detections=[10.03]))) for i in range(9)]
    pairs.append((spec(9), result(9)))  # missed
    f = summarise(pairs)
    assert f["missed_detections"] == {"abrupt_strict": 1, "all": 1}
    assert f["detection_latency_ms"]["p50"] == pytest.approx(30.0)
    assert f["detection_latency_ms"]["p95"] is None  # +inf: reported as missing, and not met
    met = {t["figure"]: t["met"] for t in check_targets(f)}
    assert met["detection_latency_ms.p50"] and not met["detection_latency_ms.p95"]


def test_empty_campaign_has_no_figures_and_meets_nothing_it_cannot_show() -> None:
    f = summarise([(spec(0, "free"), RunResult(0, "free", ok=False, error="x"))])
    assert f["faulty_runs"] == 0 and f["isolation_accuracy"] is None
    assert f["detection_latency_ms"] == {"p50": None, "p95": None}
    met = {t["figure"]: t["met"] for t in check_targets(f)}
    assert not met["detection_latency_ms.p50"] and not met["dead_motor_zeta_hat.min"]


def test_result_serialises_and_round_trips() -> None:
    import json

    trace = RobotTrace(2, detections=[1.0], isolations=[(1.1, "left")], zeta_hat=0.5, excluded_at=3.0)
    r = result(0, r2=trace)
    d = r.as_dict()
    assert d["robots"]["2"]["isolations"] == [(1.1, "left")] and d["ok"] is True
    assert result_from_dict(json.loads(json.dumps(d))) == r
    failed = RunResult(3, "dead", ok=False, error="boom", wall_s=1.5)
    assert result_from_dict(json.loads(json.dumps(failed.as_dict()))) == failed
