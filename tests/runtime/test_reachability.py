"""Robots the host cannot reach, and robots left latched by an earlier session.

A robot without TELEMETRY is *unreachable*: reported, dropped from the formation graph (its
neighbours re-form), never called faulty, and the outcome is ``degraded``.  A robot whose first
TELEMETRY says an earlier session latched it is re-armed and reported.  Simulated lockstep time.
"""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
import yaml

from host.cli import main
from host.cli_mission import DEMO_CONFIG
from host.config import parse_lab_config
from host.replay import replay
from host.runtime.mission import Mission, MissionOptions
from host.runtime.outcome import EXIT_CODES
from host.runtime.reachability import Reachability
from sim_robot.scenario import SCENARIO_DIR
from tests.runtime.link_faults import install

TEXT = DEMO_CONFIG.read_text()
CFG = parse_lab_config(TEXT, str(DEMO_CONFIG))


def _three_robot_scenario(tmp_path: Path) -> Path:
    """fault_free with robots 1-3 only: the 4-robot config's robot 4 never answers."""
    data = yaml.safe_load((SCENARIO_DIR / "fault_free.yaml").read_text())
    data["name"] = "three_robots"
    data["robots"] = [r for r in data["robots"] if r["id"] != 4]
    p = tmp_path / "three_robots.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def test_a_robot_that_never_answers_is_unreachable_not_faulty_and_the_others_reform(
    tmp_path: Path,
) -> None:
    scenario = _three_robot_scenario(tmp_path)
    lines: list[str] = []
    log = tmp_path / "log.mcap"
    m = Mission(MissionOptions(CFG, f"sim://{scenario}", config_text=TEXT, duration_s=8.0, log_path=log,
                               on_progress=lambda t, text: lines.append(text)))
    s = m.run().summary
    robots = {r["id"]: r for r in s["robots"]}
    r4 = robots[4]
    assert r4["reachability"] == "unreachable" and r4["telemetry_received"] == 0
    assert r4["unreachable_intervals"] == [[pytest.approx(1.0, abs=0.02), None]]  # after 100 silent ticks
    assert r4["at_start"] == "silent"
    # not a fault: no exclusion, no detection, healthy; the estimator was not fed
    assert not r4["excluded"] and r4["severity"] == "healthy" and r4["fault_detected_at_s"] is None
    for r in (1, 2, 3):
        assert robots[r]["reachability"] == "reachable" and not robots[r]["excluded"]
        status = m.controller.diagnostics[r].status
        assert status is not None and status.members == (1, 2, 3)  # robot 4 left the graph
    assert m.formation_errors[-1] < 0.03  # the three re-formed abreast
    assert s["outcome"] == "degraded"
    assert [(r["code"], r["robot"]) for r in s["reasons"]] == [("unreachable", 4)]
    kinds = [(e["kind"], e["robot"]) for e in m.events if e["robot"] is not None]
    assert ("unreachable", 4) in kinds and not any(k in ("detected", "excluded") for k, _ in kinds)
    assert any(re.search(r"R4 link (0%|--) P\(f\) 0.00 zeta - UNREACHABLE", text) for text in lines)
    result = replay(log)  # the log says when robot 4 was unreachable: replay re-forms the same way
    assert result.exact, result.mismatches


def test_daftc_run_against_a_silent_robot_exits_degraded(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scenario = _three_robot_scenario(tmp_path)
    cfg = tmp_path / "lab.yaml"
    cfg.write_text(TEXT)
    # the pre-arm checks refuse a team with a silent robot (exit 2): armed anyway, the mission copes
    assert main(["run", "--config", str(cfg), "--port", f"sim://{scenario}", "--duration", "2",
                 "--no-plots"]) == 2
    assert "refused to start: robot 4   answers" in capsys.readouterr().err
    rc = main(["run", "--config", str(cfg), "--port", f"sim://{scenario}", "--duration", "2", "--no-plots",
               "--skip-checks"])
    assert rc == EXIT_CODES["degraded"] != 0
    out = capsys.readouterr().out
    assert "outcome degraded" in out and "unreachable: robot 4: unreachable" in out


def test_a_robot_out_of_range_for_a_while_leaves_and_rejoins() -> None:
    m = Mission(MissionOptions(CFG, "sim://fault_free", config_text=TEXT, duration_s=8.0))
    gateway = m.transport.gateway  # type: ignore[attr-defined]
    link = gateway.robots[4].link
    clean = link.params
    original_tick = m._tick
    members: dict[float, tuple[int, ...]] = {}

    def tick(k: int, t: float) -> bool:
        link.params = replace(clean, loss=1.0) if 200 <= k < 400 else clean  # out of range 2 s .. 4 s
        if k in (250, 350, 700):
            status = m.controller.diagnostics[1].status
            assert status is not None
            members[k * 0.01] = status.members
        return original_tick(k, t)

    m._tick = tick  # type: ignore[method-assign]
    s = m.run().summary
    r4 = {r["id"]: r for r in s["robots"]}[4]
    ((start, end),) = r4["unreachable_intervals"]
    assert start == pytest.approx(3.0, abs=0.03)  # 100 silent ticks after 2.0 s
    assert end == pytest.approx(4.1, abs=0.05)  # 10 ticks of TELEMETRY after 4.0 s
    assert members == {2.5: (1, 2, 3, 4), 3.5: (1, 2, 3), 7.0: (1, 2, 3, 4)}  # left, then rejoined
    assert r4["reachability"] == "reachable" and not r4["excluded"] and r4["fault_detected_at_s"] is None
    assert s["outcome"] == "degraded"
    assert [(r["code"], r["robot"]) for r in s["reasons"]] == [("unreachable", 4)]
    assert m.formation_errors[-1] < 0.05  # back in its slot by the end


def test_robots_latched_by_an_earlier_session_are_rearmed_and_reported(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    cut = install(monkeypatch, start=1e9)  # cut:// never cut: two sessions on one emulated gateway
    first = Mission(MissionOptions(CFG, "cut://fault_free", config_text=TEXT, duration_s=1.0))
    gateway = first.transport.gateway  # type: ignore[attr-defined]
    assert first.run().summary["outcome"] == "completed"
    assert all(gateway.robots[r].firmware.estop for r in (1, 2, 3, 4))  # the first run's exit E-STOP
    last_seq = gateway.robots[1].firmware.last_seq
    cut.new_session()
    second = Mission(MissionOptions(CFG, "cut://fault_free", config_text=TEXT, duration_s=3.0))
    driving: list[bool] = []
    original_tick = second._tick

    def tick(k: int, t: float) -> bool:
        if k == 200:
            driving.append(all(any(gateway.robots[r].firmware.duties()) for r in (1, 2, 3, 4)))
        return original_tick(k, t)

    second._tick = tick  # type: ignore[method-assign]
    s = second.run().summary
    robots = {r["id"]: r for r in s["robots"]}
    for r in (1, 2, 3, 4):
        assert robots[r]["at_start"] == "estop_latched" and robots[r]["rearmed"]
        assert robots[r]["max_gap_ticks"] <= 3
    rearmed = [e for e in second.events if e["kind"] == "rearmed"]
    assert len(rearmed) == 4 and f"last command seq {last_seq}" in rearmed[0]["text"]
    assert driving == [True]
    assert s["outcome"] == "completed", s["reasons"]


def test_reachability_counts_silent_and_heard_ticks() -> None:
    reach = Reachability([1, 2], unreachable_after=3, reachable_after=2)
    changes: list[Any] = []
    heard = [{1, 2}, {1}, {1}, {1}, {1, 2}, {1}, {1, 2}, {1, 2}]
    for k, h in enumerate(heard):
        changes += [(k, r, ok) for r, ok in reach.update(k * 0.01, h)]
    assert changes == [(3, 2, False), (7, 2, True)]  # 3 silent ticks; 2 heard in a row (not 1)
    assert reach.robots[2].intervals == [[0.03, 0.07]] and reach.unreachable() == []
    assert reach.unreachable_s(2, 1.0) == pytest.approx(0.04)
