"""The pre-arm checks on a keyed team (issue 15; host/check/drive.py, host/check/keys.py).

The emulated robots are keyed (a scenario's ``auth:``): the checks drive them through the
authenticated path (radio schedule v2, sealed units, opened uplinks), every family still gives its
verdict, and each robot gets an ``auth`` verdict.  "Hardware" keys: the in-process emulator is made
to keep its keys to itself (``unit_auth_for`` -> None, as a real gateway, which holds no key), so
the checks read the lab's key file; a robot whose EEPROM key differs, a key file without a robot,
a missing key file and one readable by others each fail ``auth`` naming the robot or the file,
and no key byte ever shows in what the user sees.
"""

from __future__ import annotations

import json
import os
from functools import cache
from pathlib import Path

import pytest

import host.check.run as check_run
from host.check.result import GATEWAY
from host.check.run import CheckReport, run_checks
from host.cli import main
from host.config import parse_lab_config
from host.keys import KeyEntry, generate, read_key_file, state_path, write_key_file
from host.link.auth import RobotKey
from sim_robot.scenario import SCENARIO_DIR

TEAM = "robots: [1, 2, 3, 4]\n"
BRINGUP = SCENARIO_DIR / "bringup"
PER_ROBOT = {"answers", "versions", "battery", "imu.alive", "imu.gyro_bias", "imu.gravity", "wheels",
             "failsafe", "auth"}


def keyed_scenario(folder: Path, name: str, keys: str = "generate") -> Path:
    """bringup/NAME with its robots keyed (``keys``: generate, or a key file's path)."""
    out = folder / f"{name}_keyed.yaml"
    out.write_text((BRINGUP / f"{name}.yaml").read_text() + f"\nauth: {{keys: {keys}}}\n")
    return out


@cache
def _generated(name: str) -> CheckReport:
    import tempfile

    folder = Path(tempfile.mkdtemp(prefix="checks_keyed_"))
    return run_checks(parse_lab_config(TEAM), f"sim://{keyed_scenario(folder, name)}")


def test_a_keyed_team_passes_every_check_through_the_authenticated_path() -> None:
    report = _generated("healthy")
    assert report.ok, "\n".join(r.line() for r in report.failed)
    for r in (1, 2, 3, 4):
        assert {c.check for c in report.results if c.robot == r} == PER_ROBOT
    auth = [c for c in report.results if c.check == "auth"]
    assert all(c.ok and "uplinks authenticated, 0 refused" in c.why for c in auth), auth
    # uplinks in v2 ride the tick's own slot: a round trip of one tick
    answers = [c for c in report.results if c.check == "answers"]
    assert all("link 100%" in c.why and "round trip p90 10 ms" in c.why for c in answers), answers
    failsafe = [c for c in report.results if c.check == "failsafe"]
    for c in failsafe:
        ms = float(c.why.split("latched ")[1].split(" ms")[0])
        assert 100 <= ms <= 130 and "wheels stopped" in c.why, c.why
    gw = next(c for c in report.results if c.robot == GATEWAY)
    assert "protocol v2" in gw.why


@pytest.mark.parametrize(("name", "robot", "check", "words"), [
    ("reversed_motor", 2, "wheels", "the right motor turns backwards"),
    ("slow_failsafe", 4, "failsafe", "later than 200 ms"),
    ("low_battery", 3, "battery", "5.20 V, below 5.50 V"),
])
def test_a_keyed_team_still_names_each_planted_defect(name: str, robot: int, check: str, words: str) -> None:
    report = _generated(name)
    assert [(r.robot, r.check) for r in report.failed] == [(robot, check)], [r.line() for r in report.failed]
    assert words in report.failed[0].why


def test_without_the_authenticated_path_a_keyed_team_fails(monkeypatch: pytest.MonkeyPatch,
                                                           tmp_path: Path) -> None:
    """The planted bug: the checks drive v1 without a sealer.  A keyed robot refuses v1 COMMANDs,
    so its wheels never turn and it reports READY: the check fails (what it did before)."""
    monkeypatch.setattr(check_run, "unit_auth_for", lambda *a, **k: None)
    report = run_checks(parse_lab_config(TEAM), f"sim://{keyed_scenario(tmp_path, 'healthy')}",
                        ["answers", "wheels"])
    assert not report.ok
    assert {r.check for r in report.failed} >= {"wheels"}
    assert not any(r.check == "auth" for r in report.results)  # no key, no auth verdict


# ---- keys in the lab's key file (the emulator keeps its own, as a gateway holds none) -----------

@pytest.fixture
def hardware(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(check_run, "unit_auth_for", lambda *a, **k: None)


def _robot_keys(tmp_path: Path) -> Path:
    """The key file the emulated robots were 'flashed' with."""
    path = tmp_path / "robots.keys"
    generate(path, [1, 2, 3, 4])
    return path


def _lab_keys(tmp_path: Path, robots: Path, change: int | None = None, drop: int | None = None) -> Path:
    """The lab's key file: the robots' keys, robot ``change``'s replaced, robot ``drop``'s left out."""
    entries = read_key_file(robots)
    if change is not None:
        entries[change] = KeyEntry(RobotKey(change, os.urandom(16)))
    if drop is not None:
        del entries[drop]
    path = tmp_path / "lab.keys"
    write_key_file(path, entries)
    return path


def _secrets(*paths: Path) -> list[str]:
    out = []
    for p in paths:
        for e in read_key_file(p).values():
            out += [e.key.secret().hex(), e.key.secret().hex().upper()]
    return out


def _shown(report: CheckReport) -> str:
    return "\n".join(r.line() for r in report.results) + json.dumps(report.as_dict())


def test_the_lab_key_file_drives_the_team_and_its_counters_are_saved(hardware: None, tmp_path: Path) -> None:
    robots = _robot_keys(tmp_path)
    lab = _lab_keys(tmp_path, robots)
    report = run_checks(parse_lab_config(TEAM), f"sim://{keyed_scenario(tmp_path, 'healthy', str(robots))}",
                        ["answers", "failsafe"], key_file=lab)
    assert report.ok, "\n".join(r.line() for r in report.failed)
    assert [r.robot for r in report.results if r.check == "auth" and r.ok] == [1, 2, 3, 4]
    # the counters the checks used are reserved beside the key file (mode 0600): the mission
    # after them continues above
    state = json.loads(state_path(lab).read_text())
    assert sorted(state["robots"]) == ["1", "2", "3", "4"]
    assert all(s["tx_reserved"] > 0 for s in state["robots"].values())
    assert state_path(lab).stat().st_mode & 0o777 == 0o600


def test_a_robot_with_another_key_fails_auth_by_name(hardware: None, tmp_path: Path) -> None:
    robots = _robot_keys(tmp_path)
    lab = _lab_keys(tmp_path, robots, change=3)
    report = run_checks(parse_lab_config(TEAM), f"sim://{keyed_scenario(tmp_path, 'healthy', str(robots))}",
                        ["answers"], key_file=lab)
    bad = [(r.robot, r.check) for r in report.failed]
    assert bad == [(3, "answers"), (3, "auth")], bad
    auth = next(r for r in report.failed if r.check == "auth")
    assert "robot 3" in auth.line() and "its key is not the key file's" in auth.why, auth.line()
    assert "daftc keys eeprom --rotate --robot 3" in auth.fix
    assert all(r.ok for r in report.results if r.robot in (1, 2, 4))
    text = _shown(report)
    assert not any(s in text for s in _secrets(robots, lab))


def test_a_key_file_without_a_team_robot_names_it_and_drives_nothing(hardware: None, tmp_path: Path) -> None:
    robots = _robot_keys(tmp_path)
    lab = _lab_keys(tmp_path, robots, drop=4)
    report = run_checks(parse_lab_config(TEAM), f"sim://{keyed_scenario(tmp_path, 'healthy', str(robots))}",
                        key_file=lab)
    assert [(r.robot, r.check) for r in report.results] == [(4, "auth")]
    assert not report.ok and "no key for robot 4" in report.results[0].why
    assert "daftc keys rotate --robots 4" in report.results[0].fix
    assert not any(s in _shown(report) for s in _secrets(robots, lab))


def test_a_missing_key_file_fails_auth_naming_the_file(hardware: None, tmp_path: Path) -> None:
    robots = _robot_keys(tmp_path)
    report = run_checks(parse_lab_config(TEAM), f"sim://{keyed_scenario(tmp_path, 'healthy', str(robots))}",
                        key_file=tmp_path / "nowhere.keys")
    assert [(r.robot, r.check, r.ok) for r in report.results] == [(GATEWAY, "auth", False)]
    assert "nowhere.keys: no such key file" in report.results[0].why


def test_a_key_file_others_can_read_is_refused(hardware: None, tmp_path: Path) -> None:
    robots = _robot_keys(tmp_path)
    lab = _lab_keys(tmp_path, robots)
    secrets = _secrets(robots, lab)
    lab.chmod(0o644)
    report = run_checks(parse_lab_config(TEAM), f"sim://{keyed_scenario(tmp_path, 'healthy', str(robots))}",
                        key_file=lab)
    assert [(r.robot, r.check, r.ok) for r in report.results] == [(GATEWAY, "auth", False)]
    assert "mode 0644" in report.results[0].why and "chmod 600" in report.results[0].why
    assert not any(s in _shown(report) for s in secrets)


# ---- daftc run / daftc check on a keyed team ------------------------------------------------------

def _lab_file(tmp_path: Path, keys: Path | None,
              before_run: str = "[answers, versions, battery, imu]") -> Path:
    from host.cli_mission import DEMO_CONFIG

    text = DEMO_CONFIG.read_text() + f"\nchecks: {{before_run: {before_run}}}\n"
    if keys is not None:
        text += f"auth: {{keys: \"{keys}\"}}\n"
    lab = tmp_path / "lab.yaml"
    lab.write_text(text)
    return lab


def test_daftc_run_arms_a_keyed_team_after_its_checks(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    scenario = keyed_scenario(tmp_path, "healthy")
    rc = main(["run", "--config", str(_lab_file(tmp_path, None)), "--port", f"sim://{scenario}",
               "--clock", "lockstep", "--duration", "1", "--out", str(out), "--no-plots"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"] == "completed"
    assert summary["checks"]["ok"] is True
    assert [r["robot"] for r in summary["checks"]["results"] if r["check"] == "auth"] == [1, 2, 3, 4]
    assert summary["security"]["authenticated"] is True


def test_daftc_run_refuses_a_robot_with_another_key(hardware: None, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    robots = _robot_keys(tmp_path)
    lab = _lab_keys(tmp_path, robots, change=2)
    out = tmp_path / "out"
    rc = main(["run", "--config", str(_lab_file(tmp_path, lab)), "--port",
               f"sim://{keyed_scenario(tmp_path, 'healthy', str(robots))}",
               "--clock", "lockstep", "--duration", "1", "--out", str(out), "--no-plots"])
    cap = capsys.readouterr()
    assert rc == 2, cap.err
    assert "refused to start: robot 2" in cap.err and "its key is not the key file's" in cap.err
    assert not out.exists()
    assert not any(s in cap.out + cap.err for s in _secrets(robots, lab))


def test_daftc_check_json_lists_the_auth_verdicts(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scenario = keyed_scenario(tmp_path, "healthy")
    rc = main(["check", "--config", str(_lab_file(tmp_path, None)), "--port", f"sim://{scenario}",
               "--only", "answers", "--json"])
    printed = capsys.readouterr().out
    assert rc == 0, printed
    doc = json.loads(printed.strip().splitlines()[-1])
    assert [r["robot"] for r in doc["results"] if r["check"] == "auth" and r["ok"]] == [1, 2, 3, 4]


def test_a_keyed_team_over_a_lockstep_stream_and_a_damaging_line(tmp_path: Path) -> None:
    """The stream daftc sim serves (?clock=host) and a seeded hostile line around it: the keyed team
    is still driven and opened (answers, wheels, auth pass; the planted reversed motor is named)."""
    scenario = keyed_scenario(tmp_path, "reversed_motor")
    for url in (f"sim://{scenario}?clock=host",
                f"hostile:flip=1e-4,drop=1e-3,dup=1e-3,garbage=0.02,seed=7:sim://{scenario}"):
        report = run_checks(parse_lab_config(TEAM), url, ("answers", "wheels"),
                            clock="lockstep" if "clock=host" in url else "auto")
        assert [(r.robot, r.check) for r in report.failed] == [(2, "wheels")], (
            url, [r.line() for r in report.failed])
        assert [r.robot for r in report.results if r.check == "auth" and r.ok] == [1, 2, 3, 4]


def test_daftc_run_on_a_keyed_team_over_a_lockstep_stream_completes(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The stream daftc sim serves ticks only on new commands: the v1 warm-up COMMANDs of a keyed
    team (their seq is not the sealed counter) must not look like copies, in the checks nor in the
    mission (before: the mission's link was lost at t = 0.02 s, 'bytes without its LINK_STATS')."""
    out = tmp_path / "out"
    scenario = keyed_scenario(tmp_path, "healthy")
    rc = main(["run", "--config", str(_lab_file(tmp_path, None)), "--port", f"sim://{scenario}?clock=host",
               "--clock", "lockstep", "--duration", "1", "--out", str(out), "--no-plots"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"] == "completed", summary["reasons"]
    assert summary["checks"]["ok"] is True
    assert summary["security"]["host"]["opened"] > 350  # 4 robots, ~1 s of uplinks


def test_keys_in_a_file_through_daftc_sim_on_a_pty(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The emulator in its own process (daftc sim, keyed from a key file) holds the robots' keys as
    EEPROMs do; the host has only the lab's key file: `daftc check` passes through a real pty, and a
    mission on a second daftc sim continues above the counters the checks saved (a forward jump the
    robots accept).  (One host session per daftc sim process: radio schedule v2 over a lockstep
    stream loses a second session's link, keyed or not -- reported, not in this area.)"""
    from sim_robot.spawn import SimProcess

    robots = _robot_keys(tmp_path)
    scenario = keyed_scenario(tmp_path, "healthy", str(robots))
    lab = _lab_file(tmp_path, robots)
    with SimProcess(str(scenario), "pty") as sim:
        rc = main(["check", "--config", str(lab), "--port", sim.endpoint, "--clock", "lockstep",
                   "--only", "answers,wheels", "--json"])
        cap = capsys.readouterr()
        assert rc == 0, cap.out
        doc = json.loads(cap.out.strip().splitlines()[-1])
        assert [r["robot"] for r in doc["results"] if r["check"] == "auth" and r["ok"]] == [1, 2, 3, 4]
    reserved = json.loads(state_path(robots).read_text())["robots"]["1"]["tx_reserved"]
    assert reserved > 0
    out = tmp_path / "out"
    with SimProcess(str(scenario), "pty") as sim:
        rc = main(["run", "--config", str(lab), "--port", sim.endpoint, "--clock", "lockstep",
                   "--duration", "0.5", "--out", str(out), "--no-plots", "--skip-checks"])
        cap2 = capsys.readouterr()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"] == "completed", summary["reasons"]
    assert rc == 0
    assert summary["security"]["host"]["opened"] > 150
    assert json.loads(state_path(robots).read_text())["robots"]["1"]["tx_reserved"] > reserved
    shown = cap.out + cap.err + cap2.out + cap2.err + json.dumps(summary)
    assert not any(s in shown for s in _secrets(robots))
