"""Authenticated robots on several gateways (issues 15 + 16; host/runtime/gateway_auth.py).

A mission on sim://two_gateways with keyed robots (``auth: {keys: generate}``: each gateway's robots
keyed by their radio ids): every unit sealed and every uplink opened per gateway, so the mission
completes; a robot of gateway 1 flashed with another key is named by its team id and gateway and
the mission does not say completed.  The lab key file (hardware: keys by team id) gives each
gateway a UnitAuth under its radio ids, with the counter state merged by team id.
"""

from __future__ import annotations

import json
import os
import re
import struct
from pathlib import Path
from typing import Any

import pytest

from host.cli_mission import DEMO_CONFIG
from host.config import parse_lab_config
from host.keys import generate, read_key_file, save_state, state_path
from host.link.auth import DIR_ROBOT_TO_HOST, Endpoint, LinkState, OpenStatus, RobotKey, tag
from host.link.errors import KeyFileError
from host.runtime.gateway_auth import TeamKeyStore, team_auths
from host.runtime.ground_truth import _emulator
from host.runtime.mission import Mission, MissionOptions
from sim_robot import robot_auth
from sim_robot.multi import MULTI_DIR

BASE = DEMO_CONFIG.read_text()
PLAN = [("a", 76, [1, 2], {1: 1, 2: 2}), ("b", 90, [3, 4], {3: 1, 4: 2})]


def keyed_two(folder: Path) -> str:
    path = folder / "two_keyed.yaml"
    path.write_text((MULTI_DIR / "two_gateways.yaml").read_text() + "\nauth: {keys: generate}\n")
    return str(path)


def mission(scenario: str, duration: float = 2.0, key_file: Path | None = None) -> Mission:
    text = (f"gateways:\n  - {{port: \"sim://{scenario}?gateway=0\", channel: 76, robots: [1, 2]}}\n"
            f"  - {{port: \"sim://{scenario}?gateway=1\", channel: 90, robots: [3, 4], radio_ids: [1, 2]}}\n"
            + BASE)
    return Mission(MissionOptions(parse_lab_config(text, "lab.yaml"), "", config_text=text,
                                  duration_s=duration, key_file=key_file))


def test_a_keyed_team_on_two_gateways_completes(tmp_path: Path) -> None:
    m = mission(keyed_two(tmp_path))
    assert all(link.session.seal is not None for link in m.links)
    s = m.run().summary
    assert s["outcome"] == "completed", s["reasons"]
    assert all(link.session.schedule == "v2" for link in m.links)
    sec = s["security"]
    assert sec["authenticated"] is True and sec["wrong_key"] == [] and sec["accepted_forged"] == 0
    assert sorted(sec["host_per_robot"]) == ["1", "2", "3", "4"]
    for r in ("1", "2", "3", "4"):
        assert sec["host_per_robot"][r]["opened"] > 190, sec["host_per_robot"]  # 2 s at 100 Hz
        assert sec["robots"][r]["opened"] > 190, sec["robots"]  # by team id, from each gateway
    assert sec["host"]["uplinks_refused"] == 0
    per = {r["id"]: r for r in s["robots"]}
    assert all(per[r]["telemetry_received"] >= 190 for r in (1, 2, 3, 4)), per


def _other_key(m: Mission, gateway: int, radio: int) -> bytes:
    """Flash the emulated robot ``radio`` of ``gateway`` with a fresh key the host does not know."""
    found = _emulator(m.links[gateway].transport)
    assert found is not None
    native = found[1].security._natives[radio]  # type: ignore[attr-defined]
    key = os.urandom(16)
    robot_auth.set_key(native, RobotKey(radio, key))
    return key


def test_a_wrong_key_on_a_robot_of_gateway_1_is_named_and_the_mission_not_completed(tmp_path: Path) -> None:
    m = mission(keyed_two(tmp_path))
    key = _other_key(m, 1, 2)  # team robot 4
    s = m.run().summary
    assert s["outcome"] != "completed"
    wrong = [r for r in s["reasons"] if r["code"] == "wrong_key"]
    assert [r["robot"] for r in wrong] == [4], s["reasons"]
    assert "robot 4 (gateway 1 (sim://" in wrong[0]["text"] and "radio id 2" in wrong[0]["text"]
    assert [w.split(": its uplinks")[0] for w in s["security"]["wrong_key"]] == [
        wrong[0]["text"].split(": its uplinks")[0]]  # (the counts in the text grow meanwhile)
    per = {r["id"]: r for r in s["robots"]}
    assert all(per[r]["telemetry_received"] >= 190 for r in (1, 2, 3)), per
    assert per[4]["telemetry_received"] == 0
    assert s["security"]["host_per_robot"]["4"]["opened"] == 0
    assert s["security"]["host_per_robot"]["4"]["bad_tag"] > 0
    text = json.dumps(s)
    assert key.hex() not in text and key.hex().upper() not in text
    for a in m.unit_auth.gateways:  # the host's keys do not show either
        for ep in a[2].auth.endpoints.values():
            assert ep.key.secret().hex() not in text


# ---- the lab key file (by team id) on several gateways ---------------------------------------------

def _uplink(key: bytes, radio: int, counter: int) -> bytes:
    """A robot's TELEMETRY_V2 payload (31 bytes) sealed by the robot ``radio`` with ``key``."""
    covered = bytes([radio]) + bytes(24)
    return covered + struct.pack("<H", counter & 0xFFFF) + tag(RobotKey(radio, key), DIR_ROBOT_TO_HOST,
                                                                radio, counter, covered)


def test_each_gateway_seals_under_its_radio_ids_with_the_team_robots_keys(tmp_path: Path) -> None:
    keys = tmp_path / "lab.keys"
    generate(keys, [1, 2, 3, 4])
    secret = {r: e.key.secret() for r, e in read_key_file(keys).items()}
    auths = team_auths(keys, [1, 2, 3, 4], PLAN, [None, None])
    assert all(a is not None for a in auths)
    gw1 = auths[1]
    assert gw1 is not None and gw1.robots == [1, 2]
    unit = gw1.seal_command(bytes([1]) + bytes(7))  # radio id 1 on gateway 1 = team robot 3
    robot3 = Endpoint(1, RobotKey(1, secret[3]), host=False)
    assert robot3.open(unit).ok
    robot1 = Endpoint(1, RobotKey(1, secret[1]), host=False)  # radio id 1 on gateway 0: another key
    assert robot1.open(unit).status is OpenStatus.BAD_TAG
    # uplinks: team robot 4's key under radio id 2 opens on gateway 1, not on gateway 0
    assert gw1.open_uplink(_uplink(secret[4], 2, 5)).ok
    gw0 = auths[0]
    assert gw0 is not None and not gw0.open_uplink(_uplink(secret[4], 2, 5)).ok


def test_the_counter_state_is_saved_by_team_id_and_keeps_other_robots(tmp_path: Path) -> None:
    keys = tmp_path / "lab.keys"
    generate(keys, [1, 2, 3, 4, 7])
    save_state(keys, {7: LinkState(12345 << 15, 99), 3: LinkState(5 << 15, 17)})
    store = TeamKeyStore(keys, [1, 2, 3, 4])
    a1 = store.unit_auth({3: 1, 4: 2})
    # robot 3's saved state starts radio id 1 of gateway 1 above what it sent before
    assert a1.next_seq(1) == (5 << 15) & 0xFFFF and a1.auth.endpoints[1].window.next == 17
    a0 = store.unit_auth({1: 1, 2: 2})
    a0.seal_command(bytes([1]) + bytes(7))
    a1.save()
    doc: dict[str, Any] = json.loads(state_path(keys).read_text())
    assert sorted(doc["robots"]) == ["1", "2", "3", "4", "7"]
    assert doc["robots"]["7"] == {"tx_reserved": 12345 << 15, "rx_next": 99}  # not in this team: kept
    assert doc["robots"]["3"]["tx_reserved"] >= 5 << 15
    assert doc["robots"]["1"]["tx_reserved"] > 0  # reserved before its first unit was sealed
    assert state_path(keys).stat().st_mode & 0o777 == 0o600


def test_a_team_robot_missing_from_the_key_file_is_named(tmp_path: Path) -> None:
    keys = tmp_path / "lab.keys"
    generate(keys, [1, 2, 3])
    with pytest.raises(KeyFileError, match="no key for robot 4"):
        team_auths(keys, [1, 2, 3, 4], PLAN, [None, None])


def test_a_mission_with_gateways_and_a_bad_key_file_stops_before_anything_moves(tmp_path: Path) -> None:
    keys = tmp_path / "lab.keys"
    generate(keys, [1, 2, 3, 4])
    keys.chmod(0o640)
    with pytest.raises(KeyFileError, match="mode 0640"):
        mission("two_gateways", key_file=keys)
    # the gateways it had opened were released: the same world opens again
    m = mission("two_gateways", duration=0.2)
    assert m.run().summary["outcome"] == "completed"


def test_a_multi_gateway_scenario_takes_generated_keys_only() -> None:
    from sim_robot.errors import ScenarioError
    from sim_robot.multi import parse_multi

    text = (MULTI_DIR / "two_gateways.yaml").read_text()
    parse_multi(text + "\nauth: {keys: generate}\n")
    with pytest.raises(ScenarioError, match=re.escape("auth: {keys: generate} only")):
        parse_multi(text + "\nauth: {keys: robots.keys}\n")


def test_the_eeprom_image_of_a_robot_on_a_gateway_carries_its_radio_id(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """On hardware the robot's tags cover its own id byte (EEPROM byte 0): on gateway 1 team robot 3
    answers as radio id 1, so its image must say 1, and the host's gateway 1 seals for that."""
    from host.cli import main

    keys = tmp_path / "lab.keys"
    generate(keys, [1, 2, 3, 4])
    lab = tmp_path / "lab.yaml"
    lab.write_text("gateways:\n  - {port: /dev/ttyUSB0, channel: 76, robots: [1, 2]}\n"
                   "  - {port: /dev/ttyUSB1, channel: 90, robots: [3, 4], radio_ids: [1, 2]}\n"
                   + BASE + "auth: {keys: lab.keys}\n")
    assert main(["keys", "eeprom", "--config", str(lab), "--robot", "3", "--port", "/dev/ttyUSB7"]) == 0
    printed = capsys.readouterr().out
    assert "robot 3's EEPROM image as radio id 1" in printed
    data = _image(tmp_path / "robot3.eeprom.hex")
    assert data[0] == 1  # the id byte: its radio id on gateway 1
    robot = Endpoint(data[0], RobotKey(data[0], data[1:17]), host=False)
    auths = team_auths(keys, [1, 2, 3, 4], PLAN, [None, None])
    assert auths[1] is not None and robot.open(auths[1].seal_command(bytes([1]) + bytes(7))).ok
    assert data[1:17].hex() not in printed
    # one gateway (no gateways:) or --radio-id: as given
    assert main(["keys", "eeprom", "--file", str(keys), "--robot", "4", "--radio-id", "2",
                 "--out", str(tmp_path / "r4.hex")]) == 0
    assert _image(tmp_path / "r4.hex")[0] == 2


def _image(path: Path) -> bytes:
    """The bytes of an Intel HEX file's data records (in order, from address 0)."""
    return b"".join(bytes.fromhex(line[9:-2]) for line in path.read_text().splitlines()
                    if line[7:9] == "00")
