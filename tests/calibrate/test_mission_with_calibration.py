"""After calibration, a team that is merely different from the nominal robot flies the paper's
missions (fault-free, partial fault, severe fault) with no false alarm and holds its formation as a
nominal team does, and a real fault is still detected, isolated and sized; without the calibration
the same team raises false alarms, and without the SMC's per-wheel inverse motor model (the twin
alone calibrated) it holds its formation ~8x worse.

The team (sim://bringup/varied_team): per-wheel motor gain 0.86..1.15, per-wheel friction ±15 %
on robots 2 and 3, per-robot chassis mass, wheel radius and friction.  The calibration is
identified on the emulator through the protocol (daftc calibrate's run_calibration), written to a
file and read back, as an operator would.  In-process emulator, simulated lockstep time, the
scenarios' seeds.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from host.calibrate.file import load_calibration, save_calibration
from host.calibrate.model import Calibration
from host.calibrate.run import run_calibration
from host.cli_mission import DEMO_CONFIG
from host.config import parse_lab_config
from host.runtime.mission import Mission, MissionOptions
from sim_robot.scenario import load_scenario

TEXT = DEMO_CONFIG.read_text()
CFG = parse_lab_config(TEXT, str(DEMO_CONFIG))


def _fly(port: str, cal: Calibration | None, duration: float | None = None) -> dict[str, Any]:
    m = Mission(MissionOptions(CFG, port, config_text=TEXT, duration_s=duration, calibration=cal))
    return m.run().summary


def _robots(summary: dict[str, Any]) -> dict[int, dict[str, Any]]:
    return {r["id"]: r for r in summary["robots"]}


@pytest.fixture(scope="module")
def calibration(tmp_path_factory: pytest.TempPathFactory) -> Calibration:
    rep = run_calibration(CFG, "sim://bringup/varied_team")
    assert rep.ok, [r.line() for r in rep.refused]
    path = save_calibration(rep.calibration, tmp_path_factory.mktemp("cal") / "lab.calibration.yaml")
    return load_calibration(path, CFG.controller.robot.r, tuple(CFG.robots))


def test_the_team_really_varies() -> None:
    sc = load_scenario("bringup/varied_team")
    gains = [g for s in sc.robots for g in (s.wiring.motor_gain_right, s.wiring.motor_gain_left)]
    assert min(gains) <= 0.87 and max(gains) >= 1.14
    assert len({s.params.m_c for s in sc.robots}) >= 3 and len({s.params.r for s in sc.robots}) >= 3
    frictions = [(m.b_viscous, m.tau_coulomb) for s in sc.robots for m in s.params.wheel_motors]
    assert len(set(frictions)) >= 4  # per-wheel friction too, not only per robot


def test_without_calibration_the_varied_team_raises_false_alarms() -> None:
    summary = _fly("sim://bringup/varied_team", None, duration=5.0)
    alarmed = [r for r in summary["robots"] if r["fault_detected_at_s"] is not None]
    assert len(alarmed) >= 2, summary["robots"]


def test_with_calibration_the_papers_mission_has_no_false_alarm(calibration: Calibration) -> None:
    summary = _fly("sim://bringup/varied_team", calibration)
    assert summary["completed"] and summary["loop"]["ticks"] == 6000
    for r in summary["robots"]:
        assert r["fault_detected_at_s"] is None and r["severity"] == "healthy" and not r["excluded"], r
    # the SMC inverts each wheel's own motor: the varied team holds its formation as a nominal one
    # does (measured 2.4 mm rms, 5.3 mm max; a nominal team on fault_free: 2.4 mm rms; planted: the
    # SMC inverting the nominal motor 19.4 mm, the two wheels' models swapped 57 mm, before the
    # per-wheel friction was added to the scenario)
    assert summary["team"]["formation_error_rms_m"] < 0.005
    assert summary["team"]["formation_error_max_m"] < 0.01


def _nominal_smc(monkeypatch: pytest.MonkeyPatch) -> None:
    """The SMC's inverse motor model back to the nominal motor for every robot (what it was before
    the per-wheel inverse), the healthy-motor twin and the odometry still calibrated: every kind of
    agents builds its SMC without the robots' wheels."""
    import host.team.agent
    import host.team.batch
    from host.control.batch import SmcBank
    from host.control.smc import DistributedSmc

    monkeypatch.setattr(host.team.batch, "SmcBank",
                        lambda n, cfg, dyn, motor, wheels=None: SmcBank(n, cfg, dyn, motor))
    monkeypatch.setattr(host.team.agent, "DistributedSmc",
                        lambda cfg, dyn, motor, wheels=None: DistributedSmc(cfg, dyn, motor))


def test_without_the_per_wheel_smc_the_calibrated_team_holds_its_formation_worse(
        calibration: Calibration, monkeypatch: pytest.MonkeyPatch) -> None:
    """The twin alone calibrated (the FDI is right) but the SMC inverting the nominal motor: no false
    alarm, yet each robot's wheels are driven off their model and the integral action only partly
    absorbs it; the formation error grows ~8x (measured 60 s: 19.5 mm rms, 24.0 mm max against
    2.4 / 5.3 mm with the per-wheel inverse)."""
    _nominal_smc(monkeypatch)
    summary = _fly("sim://bringup/varied_team", calibration, duration=20.0)
    assert summary["completed"]
    for r in summary["robots"]:
        assert r["fault_detected_at_s"] is None and r["severity"] == "healthy", r
    assert summary["team"]["formation_error_rms_m"] > 0.01


def test_with_calibration_a_real_fault_is_detected_isolated_and_sized(calibration: Calibration) -> None:
    sc = load_scenario("bringup/varied_team_fault")
    (fault,) = sc.faults.faults
    summary = _fly("sim://bringup/varied_team_fault", calibration, duration=30.0)
    robots = _robots(summary)
    r2 = robots[fault.robot]
    assert fault.start < r2["fault_detected_at_s"] <= fault.start + 0.5
    assert r2["isolated"] == fault.wheel
    assert abs(r2["zeta_hat"] - fault.loce) <= 0.03
    for r, rec in robots.items():
        if r != fault.robot:
            assert rec["fault_detected_at_s"] is None and rec["severity"] == "healthy"


def test_with_calibration_a_severe_fault_is_detected_sized_and_excluded(calibration: Calibration) -> None:
    """The paper's severe mission on the varied team: robot 2's left motor loses 70 % at 25 s; it is
    detected, isolated, sized, excluded, and nobody else is alarmed (measured: detected 25.03 s,
    ζ̂ 0.703)."""
    sc = load_scenario("bringup/varied_team_severe")
    (fault,) = sc.faults.faults
    summary = _fly("sim://bringup/varied_team_severe", calibration, duration=32.0)
    robots = _robots(summary)
    r2 = robots[fault.robot]
    assert fault.start < r2["fault_detected_at_s"] <= fault.start + 0.5
    assert r2["isolated"] == fault.wheel and r2["severity"] == "severe" and r2["excluded"]
    assert abs(r2["zeta_hat"] - fault.loce) <= 0.03
    for r, rec in robots.items():
        if r != fault.robot:
            assert rec["fault_detected_at_s"] is None and rec["severity"] == "healthy" and not rec["excluded"]


def test_a_calibrated_run_replays_bit_exactly(calibration: Calibration, tmp_path: Path) -> None:
    from host.replay import replay
    from host.runtime.runlog import read_log

    log = tmp_path / "log.mcap"
    m = Mission(MissionOptions(CFG, "sim://bringup/varied_team", config_text=TEXT, duration_s=3.0,
                               log_path=log, calibration=calibration))
    m.run()
    config = next(rec for topic, _, rec in read_log(log) if topic == "/config")
    assert sorted(config["calibration"]["robots"]) == ["1", "2", "3", "4"]
    result = replay(log)
    assert result.exact and result.ticks == 300, result.mismatches


def test_daftc_run_uses_the_labs_calibration_file(calibration: Calibration, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    from host.cli import main

    save_calibration(calibration, tmp_path / "lab.calibration.yaml")
    lab = tmp_path / "lab.yaml"
    lab.write_text(TEXT + "\ncalibration: lab.calibration.yaml\n", encoding="utf-8")
    assert main(["run", "--config", str(lab), "--port", "sim://bringup/varied_team", "--duration", "3",
                 "--no-plots", "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert f"calibration {tmp_path / 'lab.calibration.yaml'}" in out
    bad = tmp_path / "lab.calibration.yaml"
    bad.write_text(bad.read_text().replace("damping: ", "damping: -", 1))
    assert main(["run", "--config", str(lab), "--port", "sim://bringup/varied_team", "--duration", "3",
                 "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert f"{bad}:" in err and "wheels.right.damping" in err
