"""bench/fdi_run.py: configuration overrides, one real short mission, and failures reported."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from bench.fdi_run import apply_override, config_text, parse_override, run_one
from bench.fdi_stats import detection_latency_ms, false_alarms, isolation_correct
from sim_robot.campaign import FaultSpec, RunSpec, generate_campaign

DEMO = (Path(__file__).resolve().parents[2] / "host" / "demo.yaml").read_text(encoding="utf-8")


def test_parse_override() -> None:
    assert parse_override("a.b.c=true") == (["a", "b", "c"], True)
    assert parse_override("x=[1, 2]") == (["x"], [1, 2])
    assert parse_override("x=") == (["x"], None)
    for bad in ("novalue", "=3", "a..b=1", "a=[unclosed"):
        with pytest.raises(ValueError, match="--set"):
            parse_override(bad)


def test_apply_override_creates_and_refuses() -> None:
    data: dict[str, object] = {"a": {"b": 1}, "s": 3}
    apply_override(data, ["a", "c", "d"], 2)
    assert data == {"a": {"b": 1, "c": {"d": 2}}, "s": 3}
    with pytest.raises(ValueError, match="not a mapping"):
        apply_override(data, ["s", "t"], 1)


def test_config_text_sets_encoders_and_overrides() -> None:
    free = generate_campaign(1, 0, 1)[0]
    before = yaml.safe_load(DEMO)["controller"]["estimator"]["ekf"].get("measure_wheel_speeds", True)
    text = config_text(DEMO, [f"controller.estimator.ekf.measure_wheel_speeds={str(not before).lower()}",
                              "controller.estimator.hypothesis.detect_samples=4"], free)
    data = yaml.safe_load(text)
    assert data["controller"]["estimator"]["ekf"]["measure_wheel_speeds"] is (not before)
    assert data["controller"]["estimator"]["hypothesis"]["detect_samples"] == 4
    assert data["odometry"]["ticks_per_rev"] == free.ticks_per_rev != 1440
    assert data["robots"] == [1, 2, 3, 4]


def test_a_short_mission_detects_and_isolates_a_dead_motor() -> None:
    # onset after the shipped adaptive noise's start-up window (100 samples, ~1 s), during which the
    # test waits and a fault would be learnt as noise (docs/estimator.md, "Known limits")
    spec = RunSpec(0, seed=5, duration_s=3.0, fault=FaultSpec(2, "left", "dead", 1.8, 1.0))
    res = run_one(spec, DEMO, [])
    assert res.ok, res.error
    assert res.duration_s == pytest.approx(3.0)
    assert sorted(res.robots) == [1, 2, 3, 4]
    lat = detection_latency_ms(spec, res)
    assert 0 < lat < 1000
    assert isolation_correct(spec, res)
    for tr in res.robots.values():  # the trace holds edges: sorted, and isolations name a wheel
        assert tr.detections == sorted(tr.detections)
        assert all(w in ("right", "left") for _, w in tr.isolations)
    assert all(r != 2 or t < 1.8 for r, t in false_alarms(spec, res))
    assert res.robots[2].zeta_hat is not None and res.robots[2].zeta_hat > 0.5


def test_a_failing_mission_is_reported_not_raised() -> None:
    spec = generate_campaign(1, 1, 0)[0]
    res = run_one(spec, DEMO, ["controller.estimator.ekf.r_xy=-1"])
    assert not res.ok and res.error is not None
    assert "r_xy" in res.error and "mission 0" in res.error
    res = run_one(spec, "robots: [1, 2\n", [])  # not YAML
    assert not res.ok and res.error
