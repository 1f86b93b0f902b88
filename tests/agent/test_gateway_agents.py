"""``daftc agent --gateway K``: a team split across processes, each driving its gateway's robots.

The paper's four robots on sim://two_gateways (robots 1, 2 on gateway 0; 3, 4 on gateway 1 as its
radio ids 1, 2), one ``daftc agent`` process per gateway, the team bus over Zenoh in lockstep:
every robot gets exactly the COMMAND payloads the one-process mission over both gateways sends it
(sha256 over every tick's payload).  A peer process that dies mid-mission: the survivor drives its
robots to the end, its agents drop the dead process's robots from the formation (the bus's silence
watch, the health logic), and its outcome is not ``completed``.  Bad input exits 2 with the reason.
Simulated time throughout (the emulator and the bus's clock marks); skipped only when eclipse-zenoh
is not installed."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from agent_procs import agent_process as _agent
from agent_procs import free_port as _port
from agent_procs import needs_zenoh

from host.agent.gateway_group import CRASH_EXIT, GroupMission
from host.cli_mission import DEMO_CONFIG
from host.config import parse_lab_config
from host.runtime.mission import MissionOptions
from host.team.bus import InProcessBus

DURATION = 1.5
GATEWAYS = """gateways:
  - {port: "sim://two_gateways?gateway=0", channel: 76, robots: [1, 2]}
  - {port: "sim://two_gateways?gateway=1", channel: 90, robots: [3, 4], radio_ids: [1, 2]}
"""


def _lab(tmp_path: Path, name: str, backend: str = "zenoh", extra: str = "") -> Path:
    bus = (f"team_bus:\n  backend: {backend}\n  key_prefix: daftc_test/{os.getpid()}/{name}\n"
           "  deliver_timeout_s: 60.0\n  silence_after_s: 0.3\n") if backend == "zenoh" else ""
    path = tmp_path / f"{name}.yaml"
    path.write_text(GATEWAYS + bus + extra + DEMO_CONFIG.read_text())
    return path




def _pair(lab: Path, tmp_path: Path, extra_b: tuple[str, ...] = ()
          ) -> tuple[tuple[int, str], tuple[int, str]]:
    """Run gateway 0's and gateway 1's agent processes together; (exit status, stderr) of each."""
    port = _port()
    common = ["--config", str(lab), "--peers", "1", "--duration", str(DURATION), "--wait", "120"]
    a = _agent(*common, "--gateway", "0", "--listen", f"tcp/127.0.0.1:{port}",
               "--out", str(tmp_path / "a.json"))
    b = _agent(*common, "--gateway", "1", "--listen", "tcp/127.0.0.1:0", "--connect", f"tcp/127.0.0.1:{port}",
               "--out", str(tmp_path / "b.json"), *extra_b)
    try:
        out_a = a.communicate(timeout=900)
        out_b = b.communicate(timeout=900)
    finally:
        for p in (a, b):
            if p.poll() is None:
                p.kill()
                p.wait()
    return (a.returncode, out_a[1]), (b.returncode, out_b[1])


def _reference(lab: Path) -> GroupMission:
    text = lab.read_text()
    cfg = parse_lab_config(text, str(lab))
    m = GroupMission(MissionOptions(cfg, "", config_text=text, duration_s=DURATION,
                                    bus=InProcessBus(list(cfg.robots))))
    summary = m.run().summary
    assert summary["outcome"] == "completed", summary["reasons"]
    return m


@needs_zenoh
def test_two_agent_processes_send_every_robot_the_commands_of_the_one_process_mission(tmp_path: Path) -> None:
    lab = _lab(tmp_path, "split")
    ref = _reference(lab)
    assert ref.ticks_run == round(DURATION / 0.01)
    (rc_a, err_a), (rc_b, err_b) = _pair(lab, tmp_path)
    assert rc_a == 0, err_a[-3000:]
    assert rc_b == 0, err_b[-3000:]
    got_a = json.loads((tmp_path / "a.json").read_text())
    got_b = json.loads((tmp_path / "b.json").read_text())
    assert (got_a["robots"], got_b["robots"]) == ([1, 2], [3, 4])
    assert got_a["team"] == got_b["team"] == [1, 2, 3, 4]
    assert got_a["clock"] == got_b["clock"] == "lockstep"
    assert got_a["outcome"] == got_b["outcome"] == "completed", (got_a["reasons"], got_b["reasons"])
    assert got_a["ticks"] == got_b["ticks"] == ref.ticks_run
    # every COMMAND payload of every tick, bit for bit, through each process's own gateway
    digests = {**got_a["command_digest"], **got_b["command_digest"]}
    assert digests == {str(r): d for r, d in ref.digests().items()}
    assert len(set(digests.values())) == 4  # four different command streams (a digest of nothing would tie)
    for got in (got_a, got_b):
        bus = got["bus"]
        assert bus["deliver_timeouts"] == 0 and bus["silenced"] == 0 and bus["bad_payload"] == 0
        assert bus["lost"] == 0
        assert bus["peers_lost"] == 0  # the peer that ended first said goodbye: a close, not a crash
        assert bus["received"] > bus["published"] // 2 + 50  # the other process's messages came
        assert all(m == [1, 2, 3, 4] for m in got["members"].values())  # nobody dropped
        # each process drove only its own gateway, and every robot of it answered
        robots = {r["id"]: r for r in got["summary"]["robots"]}
        assert sorted(robots) == got["robots"]
        assert all(r["telemetry_received"] >= ref.ticks_run - 5 for r in robots.values())
        assert [g["port"] for g in got["summary"]["link"]["gateways"]] == [
            f"sim://two_gateways?gateway={got['gateway']}"]


@needs_zenoh
def test_a_peer_process_that_dies_is_dropped_by_the_health_logic_and_the_mission_is_not_completed(
        tmp_path: Path) -> None:
    lab = _lab(tmp_path, "crash")
    (rc_a, err_a), (rc_b, err_b) = _pair(lab, tmp_path, ("--exit-at", "0.6"))
    assert rc_b == CRASH_EXIT, err_b[-3000:]
    assert not (tmp_path / "b.json").exists()  # it crashed: nothing written
    assert rc_a == 1, err_a[-3000:]  # ran to its end, but not completed
    got = json.loads((tmp_path / "a.json").read_text())
    assert got["ticks"] == round(DURATION / 0.01)  # the survivor drove on to the end
    assert got["outcome"] == "degraded"
    codes = [(r["code"], r["robot"]) for r in got["reasons"]]
    assert ("peer_silent", 3) in codes and ("peer_silent", 4) in codes and ("peer_lost", None) in codes
    assert not any(code in ("peer_silent",) and robot in (1, 2) for code, robot in codes)
    # the health logic: the survivors' agents re-formed without the dead process's robots
    assert got["members"] == {"1": [1, 2], "2": [1, 2]}
    assert got["bus"]["silenced"] >= 2 and got["bus"]["peers_lost"] == 1
    # and its own robots kept being driven: every one answered to the end, none unreachable
    robots = {r["id"]: r for r in got["summary"]["robots"]}
    assert all(r["telemetry_received"] >= got["ticks"] - 5 for r in robots.values())
    assert all(r["reachability"] == "reachable" and not r["unreachable_intervals"] for r in robots.values())


def _run_agent(*args: str) -> tuple[int, str]:
    p = _agent(*args)
    _, err = p.communicate(timeout=300)
    return p.returncode, err


def test_a_gateway_outside_the_lab_is_refused(tmp_path: Path) -> None:
    rc, err = _run_agent("--config", str(_lab(tmp_path, "bad")), "--gateway", "2", "--duration", "0.1")
    assert rc == 2 and "--gateway 2: the lab has gateways 0..1" in err


def test_a_lab_without_gateways_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "one.yaml"
    path.write_text(DEMO_CONFIG.read_text())
    rc, err = _run_agent("--config", str(path), "--gateway", "0", "--duration", "0.1")
    assert rc == 2 and "--gateway needs a gateways: section" in err


def test_gateway_and_robots_together_are_refused(tmp_path: Path) -> None:
    rc, err = _run_agent("--config", str(_lab(tmp_path, "both")), "--gateway", "0", "--robots", "1,2",
                         "--duration", "0.1")
    assert rc == 2 and "not both" in err


def test_a_split_over_the_in_process_bus_is_refused(tmp_path: Path) -> None:
    rc, err = _run_agent("--config", str(_lab(tmp_path, "inproc", backend="inproc")), "--gateway", "1",
                         "--duration", "0.1")
    assert rc == 2 and "needs team_bus.backend: zenoh" in err


def test_the_safety_filter_in_a_split_team_is_refused(tmp_path: Path) -> None:
    lab = _lab(tmp_path, "safety", extra="")
    text = lab.read_text().replace("controller:\n", "controller:\n  safety:\n    enabled: true\n", 1)
    lab.write_text(text)
    rc, err = _run_agent("--config", str(lab), "--gateway", "0", "--duration", "0.1")
    assert rc == 2 and "controller.safety.enabled" in err and "this process's robots only" in err


def test_a_wall_clock_split_without_a_shared_start_is_refused(tmp_path: Path) -> None:
    lab = _lab(tmp_path, "wall")
    lab.write_text(lab.read_text().replace("sim://two_gateways?gateway=0", "socket://127.0.0.1:9")
                   .replace("sim://two_gateways?gateway=1", "socket://127.0.0.1:10"))
    rc, err = _run_agent("--config", str(lab), "--gateway", "0", "--duration", "0.1")
    assert rc == 2 and "needs --start-at EPOCH" in err


class _FakeClock:
    def __init__(self) -> None:
        self.t = 50.0
        self.slept_to: list[float] = []

    def now(self) -> float:
        return self.t

    def sleep_until(self, t: float) -> None:
        self.slept_to.append(t)
        self.t = max(self.t, t)


def test_the_shared_start_clock_waits_once_for_the_start_and_refuses_one_already_past() -> None:
    import time

    from host.agent.gateway_group import SharedStartClock
    from host.errors import TeamError

    inner = _FakeClock()
    clock = SharedStartClock(inner, time.time() + 1000.0)
    assert clock.now() == 50.0 and not inner.slept_to  # not armed: no wait
    clock.arm()
    assert clock.now() == pytest.approx(1050.0, abs=5.0)  # waited ~1000 s (on the fake clock)
    assert len(inner.slept_to) == 1
    assert clock.now() == inner.t and len(inner.slept_to) == 1  # once only
    late = SharedStartClock(_FakeClock(), time.time() - 3.0)
    late.arm()
    with pytest.raises(TeamError, match="passed 3"):
        late.now()


@needs_zenoh
def test_a_peer_that_never_comes_is_reported_and_no_gateway_is_driven(tmp_path: Path) -> None:
    rc, err = _run_agent("--config", str(_lab(tmp_path, "alone")), "--gateway", "0", "--peers", "1",
                         "--wait", "1", "--duration", "0.1", "--listen", "tcp/127.0.0.1:0",
                         "--connect", f"tcp/127.0.0.1:{_port()}", "--out", str(tmp_path / "a.json"))
    assert rc == 2 and "of 1 peer agent processes appeared" in err
    assert not (tmp_path / "a.json").exists()
