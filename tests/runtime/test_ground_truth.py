"""/ground_truth/faults: the emulator's fault schedule in mission time, only where there is one."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from types import SimpleNamespace

import pytest
from runlog_samples import TEXT

from host.cli_mission import DEMO_CONFIG
from host.config import LogConfig, parse_lab_config
from host.plots import read_figure_data
from host.runtime.ground_truth import TOPIC, fault_schedule_record, ground_truth
from host.runtime.mission import Mission, MissionOptions
from host.runtime.runlog import read_log
from sim_robot.scenario import load_scenario, parse_scenario


def _mission(tmp_path: Path, port: str, duration_s: float = 0.3) -> Path:
    cfg = dataclasses.replace(parse_lab_config(TEXT, str(DEMO_CONFIG)), log=LogConfig(0.5))
    path = tmp_path / "log.mcap"
    Mission(MissionOptions(cfg, port, config_text=TEXT, duration_s=duration_s, log_path=path)).run()
    return path


def test_the_log_holds_the_scenarios_faults_in_mission_time(tmp_path: Path) -> None:
    path = _mission(tmp_path, "sim://partial_fault")
    (truth,) = [rec for topic, t, rec in read_log(path) if topic == TOPIC]
    t0 = truth["emulator_t_at_start_s"]
    assert 0.0 <= t0 < 0.1  # the handshake's simulated time before the mission's t = 0
    assert truth["faults"] == [{"robot": 2, "wheel": "right", "kind": "loce", "zeta": 0.4,
                                "onset_s": pytest.approx(20.0 - t0), "at_s": 20.0, "ramp_s": 0.0,
                                "end_s": None, "duty": 0.0}]
    assert truth["scenario"] == "partial_fault" and truth["source"] == "emulator"
    data = read_figure_data(path)  # what the figures draw the onset from
    assert data.onsets(2) == [{"robot": 2, "wheel": "right", "kind": "loce", "zeta": 0.4,
                               "onset_s": pytest.approx(20.0 - t0), "ramp_s": 0.0, "end_s": None}]


def test_behind_a_hostile_line_the_ground_truth_is_still_known(tmp_path: Path) -> None:
    path = _mission(tmp_path, "hostile:seed=3:sim://severe_fault", duration_s=0.2)
    (truth,) = [rec for topic, _, rec in read_log(path) if topic == TOPIC]
    assert [(f["robot"], f["kind"]) for f in truth["faults"]] == [
        (f.robot, f.kind) for f in load_scenario("severe_fault").faults.faults]


def test_a_fault_free_scenario_says_so_and_a_real_robot_says_nothing() -> None:
    sc = parse_scenario("robots: [{id: 1, pose: [0, 0, 0]}]\n", "<t>")
    assert fault_schedule_record(sc, 0.0)["faults"] == []  # known: nothing injected
    assert ground_truth(SimpleNamespace(port="/dev/ttyUSB0")) is None  # a serial port: no emulator
    # an emulator whose clock cannot be read: nothing rather than something wrong
    assert ground_truth(SimpleNamespace(scenario=sc, gateway=SimpleNamespace())) is None


def test_dead_and_stuck_faults_name_their_zeta_honestly() -> None:
    sc = parse_scenario(
        "robots: [{id: 1, pose: [0, 0, 0]}]\nfaults:\n"
        "  - {robot: 1, wheel: left, kind: dead, at: 5.0}\n"
        "  - {robot: 1, wheel: right, kind: stuck, duty: 0.3, at: 6.0, end: 8.0}\n", "<t>")
    dead, stuck = fault_schedule_record(sc, 0.5)["faults"]
    assert (dead["zeta"], dead["onset_s"]) == (1.0, 4.5)
    assert (stuck["zeta"], stuck["onset_s"], stuck["end_s"], stuck["duty"]) == (None, 5.5, 7.5, 0.3)
