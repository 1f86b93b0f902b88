"""/ground_truth/faults: the emulator's fault schedule in mission time, only where there is one;
the figures' data fed live from the mission equals the data read back from its log."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from runlog_samples import TEXT

from host.cli_mission import DEMO_CONFIG
from host.config import LogConfig, parse_lab_config
from host.plots import read_figure_data
from host.plots_data import FigureData
from host.runtime.ground_truth import TOPIC, fault_schedule_record, ground_truth
from host.runtime.mission import Mission, MissionOptions
from host.runtime.runlog import read_log
from sim_robot.scenario import load_scenario, parse_scenario


def _mission(tmp_path: Path, port: str, tap: FigureData | None = None, duration_s: float = 1.3) -> Path:
    cfg = dataclasses.replace(parse_lab_config(TEXT, str(DEMO_CONFIG)), log=LogConfig(0.5))
    path = tmp_path / "log.mcap"
    Mission(MissionOptions(cfg, port, config_text=TEXT, duration_s=duration_s, log_path=path,
                           log_tap=tap.tap if tap is not None else None)).run()
    return path


@pytest.fixture(scope="module")
def partial(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, FigureData]:
    live = FigureData()
    return _mission(tmp_path_factory.mktemp("gt"), "sim://partial_fault", live), live.finish()


def test_the_log_holds_the_scenarios_faults_in_mission_time(partial: tuple[Path, FigureData]) -> None:
    path, _ = partial
    (truth,) = [rec for topic, t, rec in read_log(path) if topic == TOPIC]
    t0 = truth["emulator_t_at_start_s"]
    assert 0.0 <= t0 < 0.1  # the handshake's simulated time before the mission's t = 0
    assert truth["faults"] == [{"robot": 2, "wheel": "right", "kind": "loce", "zeta": 0.4,
                                "onset_s": pytest.approx(20.0 - t0), "at_s": 20.0, "ramp_s": 0.0,
                                "end_s": None, "duty": 0.0}]
    assert truth["scenario"] == "partial_fault" and truth["source"] == "emulator"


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


def test_the_live_feed_equals_the_log_read_back(partial: tuple[Path, FigureData]) -> None:
    path, live = partial
    read = read_figure_data(path)
    assert live.first_error is None
    assert live.robots == read.robots == [1, 2, 3, 4]
    for r in live.robots:
        for key, col in live.est[r].items():
            np.testing.assert_array_equal(col, read.est[r][key], err_msg=f"robot {r} {key}")
        np.testing.assert_array_equal(live.meas[r]["wR"], read.meas[r]["wR"])
        for a, b in zip(live.consistency[r].arrays(), read.consistency[r].arrays(), strict=True):
            np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(live.team["fe"], read.team["fe"])
    assert live.ground_truth == read.ground_truth is not None
    assert live.summary_team == read.summary_team is not None
    assert live.events == read.events
