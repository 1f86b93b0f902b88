"""The pre-arm checks on several gateways (issue 16; host/check/run.py).

Each ``gateways:`` entry is checked in turn on its own port, channel and radio ids (sim://two_gateways:
robots 3, 4 are radio ids 1, 2 on gateway 1); every verdict names its gateway; one gateway on the
wrong channel, or one that does not answer, fails with its name while the other passes; keyed
robots (the scenario's ``auth:``) on both gateways are checked through the authenticated path, and a
robot of gateway 1 whose key is not the host's fails ``auth`` by name.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pytest

import host.check.run as check_run
from host.check.result import GATEWAY
from host.check.run import CheckReport, run_checks
from host.cli import main
from host.cli_mission import DEMO_CONFIG
from host.config import parse_lab_config
from host.link.auth import RobotKey
from host.link.errors import LinkError
from sim_robot.multi import MULTI_DIR

BASE = DEMO_CONFIG.read_text()


def keyed_two(folder: Path) -> str:
    """two_gateways with its robots keyed (fresh keys per gateway's robots)."""
    path = folder / "two_keyed.yaml"
    path.write_text((MULTI_DIR / "two_gateways.yaml").read_text() + "\nauth: {keys: generate}\n")
    return str(path)


def lab_text(scenario: str = "two_gateways", channel1: int = 90, port1: str | None = None,
             extra: str = "") -> str:
    p1 = port1 if port1 is not None else f"sim://{scenario}?gateway=1"
    return (f"gateways:\n  - {{port: \"sim://{scenario}?gateway=0\", channel: 76, robots: [1, 2]}}\n"
            f"  - {{port: \"{p1}\", channel: {channel1}, robots: [3, 4], radio_ids: [1, 2]}}\n"
            + BASE + extra)


def check(text: str, families: tuple[str, ...] = ("answers", "versions", "failsafe"),
          raise_unreachable: bool = False) -> CheckReport:
    return run_checks(parse_lab_config(text, "lab.yaml"), "", families, raise_unreachable=raise_unreachable)


def verdicts(report: CheckReport) -> list[tuple[int, str, str, bool]]:
    return [(r.robot, r.gateway, r.check, r.ok) for r in report.results]


def test_every_gateway_is_checked_and_named() -> None:
    report = check(lab_text(), ("answers", "versions", "battery", "imu", "wheels", "failsafe"))
    assert report.ok, "\n".join(r.line() for r in report.failed)
    on = {(r.robot, r.gateway) for r in report.results}
    assert on == {(GATEWAY, "gateway 0"), (1, "gateway 0"), (2, "gateway 0"),
                  (GATEWAY, "gateway 1"), (3, "gateway 1"), (4, "gateway 1")}
    # the robots of gateway 1 answered by their radio ids and are reported by their team ids
    assert {r.check for r in report.results if r.robot == 4} == {
        "answers", "versions", "battery", "imu.alive", "imu.gyro_bias", "imu.gravity", "wheels", "failsafe"}
    line = next(r for r in report.results if r.robot == 3 and r.check == "answers").line()
    assert line.startswith("robot 3 (gateway 1) answers") and "link 100%" in line
    gw1 = next(r for r in report.results if r.robot == GATEWAY and r.gateway == "gateway 1")
    assert gw1.line().startswith("gateway 1 versions")
    doc = report.as_dict()
    assert {r["gateway"] for r in doc["results"]} == {"gateway 0", "gateway 1"}  # type: ignore[index]


def test_a_gateway_on_the_wrong_channel_fails_its_robots_by_name() -> None:
    report = check(lab_text(channel1=91), ("answers",))
    bad = [(r.robot, r.gateway, r.check) for r in report.failed]
    assert bad == [(3, "gateway 1", "answers"), (4, "gateway 1", "answers")], bad
    assert "gateways[1].channel: 91" in report.failed[0].fix and "radio id 1" in report.failed[0].fix
    assert all(r.ok for r in report.results if r.gateway == "gateway 0")


def test_a_gateway_that_does_not_answer_fails_by_name_and_the_other_is_checked(tmp_path: Path) -> None:
    missing = str(tmp_path / "ttyUSB9")
    report = check(lab_text(port1=missing), ("answers",))
    assert [(r.robot, r.gateway, r.check) for r in report.failed] == [(GATEWAY, "gateway 1", "answers")]
    bad = report.failed[0]
    assert "ttyUSB9" in bad.why and "gateways[1].port" in bad.fix
    assert bad.line().startswith("gateway 1 answers")
    assert [(r.robot, r.ok) for r in report.results if r.gateway == "gateway 0"] == [(1, True), (2, True)]
    # daftc run's pre-arm checks: a gateway that is not there fails the start with its error
    with pytest.raises(LinkError, match="ttyUSB9"):
        check(lab_text(port1=missing), ("answers",), raise_unreachable=True)


def test_keyed_robots_on_two_gateways_pass_through_the_authenticated_path(tmp_path: Path) -> None:
    report = check(lab_text(keyed_two(tmp_path)))
    assert report.ok, "\n".join(r.line() for r in report.failed)
    auth = [(r.robot, r.gateway) for r in report.results if r.check == "auth" and r.ok]
    assert auth == [(1, "gateway 0"), (2, "gateway 0"), (3, "gateway 1"), (4, "gateway 1")]
    assert all("protocol v2" in r.why for r in report.results if r.robot == GATEWAY)


def test_a_wrong_key_on_a_robot_of_gateway_1_fails_it_alone(tmp_path: Path,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    real = check_run.unit_auth_for
    wrong = os.urandom(16)

    def other_key_for_radio_2_on_gateway_1(key_file: Any, robots: Any, transport: Any) -> Any:
        auth = real(key_file, robots, transport)
        if auth is not None and "gateway=1" in transport.url:
            auth.auth.endpoints[2].key = RobotKey(2, wrong)  # the host's key for team robot 4 differs
        return auth

    monkeypatch.setattr(check_run, "unit_auth_for", other_key_for_radio_2_on_gateway_1)
    report = check(lab_text(keyed_two(tmp_path)), ("answers",))
    bad = [(r.robot, r.gateway, r.check) for r in report.failed]
    assert bad == [(4, "gateway 1", "answers"), (4, "gateway 1", "auth")], bad
    auth = report.failed[1]
    assert auth.line().startswith("robot 4 (gateway 1) auth") and "its key is not the key file's" in auth.why
    text = json.dumps(report.as_dict()) + "".join(r.line() for r in report.results)
    assert wrong.hex() not in text and wrong.hex().upper() not in text


def _lab(tmp_path: Path, text: str) -> Path:
    lab = tmp_path / "lab.yaml"
    lab.write_text(text)
    return lab


def test_daftc_run_checks_every_gateway_before_it_arms(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    rc = main(["run", "--config", str(_lab(tmp_path, lab_text(keyed_two(tmp_path)))), "--clock", "lockstep",
               "--duration", "1", "--out", str(out), "--no-plots"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"] == "completed", summary["reasons"]
    assert summary["checks"]["ok"] is True
    assert {(r["robot"], r["gateway"]) for r in summary["checks"]["results"] if r["check"] == "auth"} == {
        (1, "gateway 0"), (2, "gateway 0"), (3, "gateway 1"), (4, "gateway 1")}


def test_daftc_run_refuses_a_gateway_on_the_wrong_channel(tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    rc = main(["run", "--config", str(_lab(tmp_path, lab_text(channel1=91))), "--clock", "lockstep",
               "--duration", "1", "--out", str(out), "--no-plots"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "refused to start: robot 3 (gateway 1) answers" in err
    assert "refused to start: robot 1" not in err
    assert not out.exists()


def test_daftc_check_with_gateways_refuses_a_port(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["check", "--config", str(_lab(tmp_path, lab_text())), "--port", "sim://partial_fault"])
    err = capsys.readouterr().err
    assert rc == 2 and "--port sim://partial_fault and a gateways: section" in err, err
