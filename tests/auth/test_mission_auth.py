"""Authentication wired end to end in a mission (issue 15): the host seals and opens, the
emulator's keyed robots run the firmware's seam, a rogue transmitter attacks, summary.json says
what happened -- and no key ever shows up in what a user sees."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "runtime"))
from runlog_samples import TEXT

from host.cli_mission import DEMO_CONFIG
from host.config import LogConfig, parse_lab_config
from host.keys import generate, read_key_file
from host.link.errors import AuthError
from host.link.secure import UnitAuth, unit_auth_for
from host.runtime.mission import Mission, MissionOptions


def _cfg():  # type: ignore[no-untyped-def]
    return dataclasses.replace(parse_lab_config(TEXT, str(DEMO_CONFIG)), log=LogConfig(0.5))


def test_a_short_rogue_transmitter_mission_rejects_every_rogue_unit(tmp_path: Path) -> None:
    log = tmp_path / "log.mcap"
    m = Mission(MissionOptions(_cfg(), "sim://rogue_transmitter", config_text=TEXT, duration_s=4.0,
                               log_path=log))
    keys = [k.secret() for k in m.unit_auth.auth._keys.values()]  # type: ignore[union-attr]
    res = m.run()
    s = res.summary
    assert s["outcome"] == "completed", s["reasons"]
    sec = s["security"]
    assert sec["authenticated"] is True
    assert sec["accepted_forged"] == 0
    rogue = sec["rogue"]
    sent = sum(v for k, v in rogue.items() if k.startswith("sent_"))
    sent_up = sum(v for k, v in rogue.items() if k.startswith("uplink_sent_"))
    assert sent > 50  # 50 Hz from t = 2 s
    assert sent_up > 15  # 20 Hz from t = 2 s, every kind
    assert all(rogue[f"uplink_sent_{k}"] > 0 for k in ("forged", "replayed", "reordered", "bitflip"))
    assert sec["forged_rejected"] + sec["replayed_rejected"] == sent + sent_up
    assert rogue["uplink_accepted_forged"] == 0
    up_rejected = rogue["uplink_forged_rejected"] + rogue["uplink_replayed_rejected"]
    assert up_rejected == sent_up
    for r in ("1", "2", "3", "4"):
        assert sec["robots"][r]["opened"] > 350  # the genuine commands (4 s at 100 Hz)
        assert sec["host_per_robot"][r]["opened"] > 350  # and their uplinks
        # what the robot reported in its uplinks' auth_failures = what it refused (but the
        # refusals after its last authenticated uplink)
        refused = sec["robots"][r]["auth_refused"] + sec["robots"][r]["v1_refused"]
        assert refused > 0
        assert refused - 3 <= sec["host_per_robot"][r]["robot_reported"] <= refused
    # every rogue uplink the gateway relayed was refused by the host, and nothing else was
    relayed = up_rejected - rogue["rogue_uplinks_dropped_by_gateway"]
    assert sec["host"]["uplinks_refused"] == relayed
    assert sec["host"]["bad_tag"] + sec["host"]["replayed"] == relayed
    assert sec["wrong_key"] == []
    text = json.dumps(s) + log.read_bytes().hex()
    for k in keys:
        assert k.hex() not in text and k.hex().upper() not in text


def test_an_unauthenticated_mission_says_so() -> None:
    m = Mission(MissionOptions(_cfg(), "sim://fault_free", config_text=TEXT, duration_s=0.3))
    assert m.unit_auth is None
    s = m.run().summary
    assert s["security"] == {"authenticated": False, "forged_rejected": 0, "replayed_rejected": 0,
                             "accepted_forged": 0}


def test_a_key_file_without_a_team_robot_names_it_and_no_key(tmp_path: Path) -> None:
    keys = tmp_path / "lab.keys"
    generate(keys, [1, 2, 4])
    secret = read_key_file(keys)[1].key.secret().hex()
    with pytest.raises(AuthError, match="robot 3") as e:
        unit_auth_for(keys, [1, 2, 3, 4])
    assert secret not in str(e.value)
    with pytest.raises(AuthError, match="robot 3"):
        Mission(MissionOptions(_cfg(), "sim://fault_free", config_text=TEXT, duration_s=0.3,
                               key_file=keys))


def test_a_robot_with_another_key_is_refused_by_the_host_and_named(tmp_path: Path) -> None:
    from host.link.auth import RobotKey
    from sim_robot import robot_auth
    from sim_robot.native import NativeRobot

    host = UnitAuth({2: RobotKey(2, b"\x01" * 16)}, [2])
    robot = NativeRobot(2, 100, 0x0F)
    robot_auth.set_key(robot, RobotKey(2, b"\x02" * 16))  # provisioned with another key
    for _ in range(12):
        assert not host.open_uplink(robot_auth.uplink(robot)[1:]).ok
    with pytest.raises(AuthError, match="robot 2: 12 units failed authentication") as e:
        host.check_keys()
    assert "0101" not in str(e.value) and "0202" not in str(e.value)


def test_a_robot_with_a_wrong_key_is_named_in_the_run_and_the_summary(tmp_path: Path) -> None:
    from host.link.auth import RobotKey
    from host.link.secure import _emulator_security
    from sim_robot import robot_auth

    log = tmp_path / "log.mcap"
    warnings: list[str] = []
    m = Mission(MissionOptions(_cfg(), "sim://rogue_transmitter", config_text=TEXT, duration_s=2.0,
                               log_path=log, on_warning=warnings.append))
    keys = [k.secret() for k in m.unit_auth.auth._keys.values()]  # type: ignore[union-attr]
    wrong = b"\x5a" * 16
    sec_emu = _emulator_security(m.transport)
    robot_auth.set_key(sec_emu._natives[3], RobotKey(3, wrong))  # type: ignore[attr-defined]
    s = m.run().summary
    want = "robot 3: its uplinks fail authentication: wrong key?"
    assert s["outcome"] != "completed"
    named = [r for r in s["reasons"] if r["code"] == "wrong_key"]
    assert [r["robot"] for r in named] == [3] and named[0]["text"].startswith(want)
    assert any(w.startswith(want) for w in warnings)
    assert [w for w in s["security"]["wrong_key"] if w.startswith(want)]
    host = s["security"]["host_per_robot"]
    assert host["3"]["opened"] == 0 and host["3"]["bad_tag"] >= 5  # it does talk (10 Hz)
    assert all(host[r]["opened"] > 150 for r in ("1", "2", "4"))  # the others are fine
    assert s["security"]["robots"]["3"]["auth_refused"] > 150  # it refused every unit
    text = json.dumps(s) + log.read_bytes().hex() + " ".join(warnings)
    for k in (*keys, wrong):
        assert k.hex() not in text and k.hex().upper() not in text
    assert "/security" in log.read_bytes().decode("latin-1")
