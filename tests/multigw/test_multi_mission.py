"""Several gateways in one mission (issue 16; host/runtime/gateway_link.py, sim_robot/multi.py).

In simulated lockstep time on the in-process emulator: the paper's four robots on two gateways
(sim://two_gateways, robots 3, 4 are radio ids 1, 2 on gateway 1), 64 robots on 4 x 16
(sim://four_gateways).  One gateway's port is pulled mid-mission (MultiWorld.unplug: its reads,
writes and opens fail, as a vanished USB device) and maybe plugged back.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from host.cli_mission import DEMO_CONFIG
from host.config import LabConfig, parse_lab_config
from host.replay import replay
from host.runtime.mission import Mission, MissionOptions
from host.runtime.runlog import RunLogReader
from sim_robot.multi import world

BASE = DEMO_CONFIG.read_text()
TWO = """gateways:
  - {port: "sim://two_gateways?gateway=0", channel: 76, robots: [1, 2]}
  - {port: "sim://two_gateways?gateway=1", channel: CH1, robots: [3, 4], radio_ids: [1, 2]}
"""


def two(channel1: int = 90, policy: str = "resume") -> tuple[LabConfig, str]:
    text = TWO.replace("CH1", str(channel1)) + BASE
    cfg = parse_lab_config(text, "lab.yaml")
    return replace(cfg, gateway=replace(cfg.gateway, on_link_loss=policy)), text


def run(cfg: LabConfig, text: str, duration: float,
        log: Path | None = None) -> tuple[Mission, dict[str, Any]]:
    m = Mission(MissionOptions(cfg, "", config_text=text, duration_s=duration, log_path=log))
    return m, m.run().summary


def robots(summary: dict[str, Any]) -> dict[int, dict[str, Any]]:
    return {r["id"]: r for r in summary["robots"]}


def test_two_gateways_complete_with_every_robot_heard_through_its_own() -> None:
    cfg, text = two()
    m, s = run(cfg, text, 2.0)
    assert s["outcome"] == "completed", s["reasons"]
    per = robots(s)
    assert all(per[r]["telemetry_received"] >= 195 for r in (1, 2, 3, 4)), per
    gws = s["link"]["gateways"]
    assert [(g["port"], g["channel"], g["robots"], g["radio_ids"]) for g in gws] == [
        ("sim://two_gateways?gateway=0", 76, [1, 2], [1, 2]),
        ("sim://two_gateways?gateway=1", 90, [3, 4], [1, 2])]
    # each emulated gateway was configured with its own robots (radio ids) and drove them
    e0, e1 = (link.transport.gateway for link in m.links)  # type: ignore[attr-defined]
    assert e0 is not e1 and e0.team() == e1.team() == [1, 2]
    assert all(e.slot(r)["acked"] >= 190 for e in (e0, e1) for r in (1, 2))
    assert max(m.formation_errors[100:]) < 0.05  # the four flew the formation together
    # robot 3 is radio 1 of gateway 1: its TELEMETRY (team id 3) moved that robot, not gateway 0's
    assert abs(e1.robots[1].state.y - (-0.25)) < 0.05 and abs(e0.robots[1].state.y - 0.75) < 0.05
    assert e1.robots[1].state.x > 0.15


def test_64_robots_on_4_gateways_of_16_complete() -> None:
    team = list(range(1, 65))
    gws = "gateways:\n" + "".join(
        f"  - {{port: \"sim://four_gateways?gateway={g}\", channel: {70 + 5 * g}, "
        f"robots: {team[16 * g:16 * g + 16]}, radio_ids: {list(range(16))}}}\n" for g in range(4))
    start = BASE.index("  formation:\n")
    end = BASE.index("\n", BASE.index("[[0.0, 0.75]", start)) + 1
    radius = max(0.3 * max(1.0, math.sqrt(16)), 0.21 / math.sin(math.pi / 64))  # the scenario's polygon
    text = gws + BASE[:start] + f"  formation:\n    radius: {radius:.4f}\n" + BASE[end:]
    text = text.replace("robots: [1, 2, 3, 4]", f"robots: {team}", 1)
    m, s = run(parse_lab_config(text, "lab.yaml"), text, 1.0)
    assert s["outcome"] == "completed", s["reasons"][:3]
    per = robots(s)
    assert sorted(per) == team and all(per[r]["telemetry_received"] >= 95 for r in team)
    assert [len(g["robots"]) for g in s["link"]["gateways"]] == [16, 16, 16, 16]
    assert max(m.formation_errors[50:]) < 0.05


def test_a_lost_gateway_loses_only_its_robots_and_the_outcome_names_it() -> None:
    w = world("two_gateways")
    w.unplug(1, 1.0)  # gateway 1's cable pulled at 1 s, for good
    cfg, text = two()
    m, s = run(cfg, text, 3.0)
    assert s["outcome"] == "degraded" and s["loop"]["ticks"] == 300  # ran to its end
    (lost,) = [r for r in s["reasons"] if r["code"] == "link_lost"]
    assert lost["text"].startswith("gateway 1 (sim://two_gateways?gateway=1) link lost at t = ")
    assert "never reconnected" in lost["text"] and "Input/output error" in lost["text"]
    assert {r["robot"] for r in s["reasons"] if r["code"] == "unreachable"} == {3, 4}
    (loss,) = s["link"]["losses"]
    assert loss["gateway"] == "gateway 1 (sim://two_gateways?gateway=1)" and loss["end_s"] is None
    assert 0.9 < loss["detected_s"] < 1.05
    g0, g1 = s["link"]["gateways"]
    assert g0["losses"] == [] and g0["up_at_end"] and not g1["up_at_end"]
    per = robots(s)
    # robots 3, 4: unreachable from the loss on (at once, not after the count)
    for r in (3, 4):
        assert per[r]["reachability"] == "unreachable"
        assert per[r]["unreachable_intervals"] == [[loss["detected_s"], None]]
    # robots 1, 2 kept being controlled through gateway 0 to the end
    for r in (1, 2):
        assert per[r]["reachability"] == "reachable" and per[r]["telemetry_received"] >= 295
        assert per[r]["max_gap_ticks"] <= 2
    e0, e1 = (link.transport.gateway for link in m.links)  # type: ignore[attr-defined]
    assert e0.robots[1].state.x > 0.35  # still driving at the end (0.15 m/s for 3 s)
    # gateway 1's robots stopped by their own failsafe once their last command expired
    assert all(e1.robots[r].firmware.duties() == (0.0, 0.0) for r in (1, 2))
    x_stop = e1.robots[1].state.x
    assert x_stop < 0.25  # they stopped near where the link went (about 0.15 m)
    events = [e for e in m.events if e["kind"] in ("link_lost", "unreachable")]
    assert events[0]["kind"] == "link_lost" and "gateway 1" in events[0]["text"]
    assert {e["robot"] for e in events[1:]} == {3, 4}


def test_every_gateway_lost_for_good_stays_lost_and_the_others_plugged_back_return() -> None:
    w = world("two_gateways")
    w.unplug(0, 0.5, 1.0)
    w.unplug(1, 0.5)  # for good: with both ports closed at once the world must stay the same
    cfg, text = two()
    _, s = run(cfg, text, 2.0)
    g0, g1 = s["link"]["gateways"]
    assert g0["reconnects"] == 1 and g0["up_at_end"]
    assert g1["reconnects"] == 0 and not g1["up_at_end"]
    per = robots(s)
    assert [per[r]["reachability"] for r in (1, 2, 3, 4)] == ["reachable"] * 2 + ["unreachable"] * 2
    fresh = world("two_gateways")
    assert fresh is not w  # the mission's end released it: a new run starts afresh
    fresh.release()


def test_a_gateway_plugged_back_restores_its_robots(tmp_path: Path) -> None:
    w = world("two_gateways")
    w.unplug(1, 1.0, 1.6)
    cfg, text = two()
    m, s = run(cfg, text, 4.0, tmp_path / "log.mcap")
    assert s["outcome"] == "degraded"  # honest: a link was lost, even if it came back
    (lost,) = [r for r in s["reasons"] if r["code"] == "link_lost"]
    assert "gateway 1" in lost["text"] and "reconnected at" in lost["text"]
    (loss,) = s["link"]["losses"]
    assert loss["end_s"] is not None and 1.6 <= loss["end_s"] < 2.2
    g0, g1 = s["link"]["gateways"]
    assert g1["reconnects"] == 1 and g1["up_at_end"] and g0["reconnects"] == 0
    per = robots(s)
    for r in (3, 4):
        assert per[r]["reachability"] == "reachable"
        ((a, b),) = per[r]["unreachable_intervals"]
        assert a == loss["detected_s"] and b is not None and b < loss["end_s"] + 0.5
    e1 = m.links[1].transport.gateway  # type: ignore[attr-defined]
    assert e1.slot(1)["acked"] > 150  # after the reconnect: a new CONFIG, and driven again
    # stopped by the failsafe at about 0.15 m while the cable was out, then driven on: at 0.15 m/s
    # the reference is at 0.6 m at 4 s; they catch up after rejoining
    assert all(e1.robots[r].state.x > 0.35 for r in (1, 2)), [e1.robots[r].state.x for r in (1, 2)]
    ticks = [rec for topic, _, rec in RunLogReader(tmp_path / "log.mcap") if topic == "/tick"]
    assert [rec["gateways_up"] for rec in ticks[95:105]].count([True, False]) >= 1
    assert ticks[-1]["gateways_up"] == [True, True]
    result = replay(tmp_path / "log.mcap")  # the controller's decisions replay from the log alone
    assert result.ticks == 400 and result.exact, result.mismatches


def test_a_lost_gateway_aborts_under_the_abort_policy_and_says_which() -> None:
    world("two_gateways").unplug(0, 0.5)
    cfg, text = two(policy="abort")
    _, s = run(cfg, text, 2.0)
    assert s["outcome"] == "aborted"
    assert s["reasons"][0]["code"] == "link_lost"
    assert s["reasons"][0]["text"].startswith("gateway 0 (sim://two_gateways?gateway=0) link lost at t = 0.")


def test_a_wrong_channel_in_the_lab_file_reaches_none_of_that_gateways_robots() -> None:
    cfg, text = two(channel1=91)  # the robots of gateway 1 listen on 90
    _, s = run(cfg, text, 1.5)
    assert s["outcome"] == "degraded"
    assert {r["robot"] for r in s["reasons"] if r["code"] == "unreachable"} == {3, 4}
    assert s["link"]["losses"] == []  # the gateway itself answers: its link is up


def test_a_key_file_on_several_gateways_is_read_not_refused(tmp_path: Path) -> None:
    # keys x gateways run (tests/multigw/test_multi_keys.py); a key file that is not there is
    # named at the start, before anything moves
    from host.link.errors import KeyFileError

    cfg, text = two()
    with pytest.raises(KeyFileError, match="no such key file"):
        Mission(MissionOptions(cfg, "", config_text=text, duration_s=0.1, key_file=tmp_path / "keys.json"))


def test_two_gateways_behind_a_damaging_line_complete_and_release_their_world() -> None:
    text = (TWO.replace("CH1", "90").replace('"sim://two', '"hostile:flip=1e-5,seed=3:sim://two')
            + BASE)
    cfg = parse_lab_config(text, "lab.yaml")
    m, s = run(cfg, text, 1.5)
    assert s["outcome"] in ("completed", "degraded"), s["reasons"]
    assert all(r["telemetry_received"] > 100 for r in s["robots"])
    used = m.links[0].transport.inner._world  # type: ignore[attr-defined]
    assert world("two_gateways") is not used  # released through the hostile wrapper
    world("two_gateways").release()
