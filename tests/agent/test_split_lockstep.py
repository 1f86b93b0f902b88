"""``daftc agent``: a 4-robot mission split over two processes, in lockstep over Zenoh, computes
exactly what one process computes (every robot's COMMANDs and ζ̂, tick for tick: sha256 digests),
and the failure paths (a split without Zenoh, robots outside the team, a peer that never comes)
exit 2 with the reason.  Skipped only when eclipse-zenoh is not installed."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from agent_procs import agent_process as _agent
from agent_procs import free_port as _port
from agent_procs import needs_zenoh

from host.agent.group import run_group
from host.agent.world import WorldFault
from host.cli_mission import DEMO_CONFIG
from host.config import parse_lab_config
from host.team.bus import InProcessBus

DURATION = "2.0"
FAULT = "2:right:0.6:1.0"


def _lab(tmp_path: Path, backend: str = "zenoh") -> Path:
    section = (f"team_bus:\n  backend: {backend}\n  key_prefix: daftc_test/{os.getpid()}/agent\n"
               f"  deliver_timeout_s: 60.0\n") if backend == "zenoh" else ""
    path = tmp_path / "lab.yaml"
    path.write_text(section + DEMO_CONFIG.read_text())
    return path




@needs_zenoh
def test_a_team_split_over_two_processes_computes_exactly_what_one_process_does(tmp_path: Path) -> None:
    lab = _lab(tmp_path)
    cfg = parse_lab_config(lab.read_text())
    team = list(cfg.robots)
    assert team == [1, 2, 3, 4]
    ref = run_group(cfg.controller, team, team, InProcessBus(team), duration=float(DURATION),
                    dt=cfg.loop.period_s, seed=1, faults=[WorldFault(2, "right", 0.6, 1.0)])
    port = _port()
    common = ["--config", str(lab), "--peers", "1", "--duration", DURATION, "--fault", FAULT, "--wait", "120"]
    a = _agent(*common, "--robots", "1,2", "--listen", f"tcp/127.0.0.1:{port}",
               "--out", str(tmp_path / "a.json"))
    b = _agent(*common, "--robots", "3,4", "--listen", "tcp/127.0.0.1:0",
               "--connect", f"tcp/127.0.0.1:{port}", "--out", str(tmp_path / "b.json"))
    try:
        out_a = a.communicate(timeout=600)
        out_b = b.communicate(timeout=600)
    finally:
        for p in (a, b):
            if p.poll() is None:
                p.kill()
                p.wait()
    assert a.returncode == 0, out_a[1][-2000:]
    assert b.returncode == 0, out_b[1][-2000:]
    got_a = json.loads((tmp_path / "a.json").read_text())
    got_b = json.loads((tmp_path / "b.json").read_text())
    assert got_a["robots"] == [1, 2] and got_b["robots"] == [3, 4]
    assert got_a["ticks"] == got_b["ticks"] == ref.ticks == 200
    digests = {**got_a["digest"], **got_b["digest"]}
    assert digests == {str(r): d for r, d in ref.digest.items()}  # every COMMAND and ζ̂, bit for bit
    poses = {**got_a["final_pose"], **got_b["final_pose"]}
    assert poses == {str(r): list(p) for r, p in ref.final_pose.items()}
    for got in (got_a, got_b):
        assert got["bus"]["deliver_timeouts"] == 0 and got["bus"]["silenced"] == 0
        assert got["bus"]["bad_payload"] == 0 and got["bus"]["lost"] == 0
        # the neighbours in the other process are read one tick old, as in one process
        ages = got["neighbour_age_ms"]
        assert max(ages) == pytest.approx(10.0) and min(ages) == pytest.approx(10.0)
    # the coupling crossed the processes: robot 2 sits next to robot 3 (ring 1-2-3-4-1), and a
    # split without the other half's messages would differ
    assert got_a["bus"]["received"] > got_a["bus"]["published"]


def test_a_split_team_without_zenoh_is_refused(tmp_path: Path) -> None:
    lab = _lab(tmp_path, backend="inproc")
    p = _agent("--config", str(lab), "--robots", "1,2", "--duration", "0.1")
    _, err = p.communicate(timeout=300)
    assert p.returncode == 2 and "needs team_bus.backend: zenoh" in err


def test_robots_outside_the_team_are_refused(tmp_path: Path) -> None:
    lab = _lab(tmp_path, backend="inproc")
    p = _agent("--config", str(lab), "--robots", "1,7", "--duration", "0.1")
    _, err = p.communicate(timeout=300)
    assert p.returncode == 2 and "robots [7] are not in the team" in err


@needs_zenoh
def test_a_peer_that_never_comes_is_reported_and_nothing_runs(tmp_path: Path) -> None:
    lab = _lab(tmp_path)
    p = _agent("--config", str(lab), "--robots", "1,2", "--peers", "1", "--wait", "1", "--duration", "0.1",
               "--listen", "tcp/127.0.0.1:0", "--connect", f"tcp/127.0.0.1:{_port()}",
               "--out", str(tmp_path / "a.json"))
    _, err = p.communicate(timeout=300)
    assert p.returncode == 2 and "of 1 peer agent processes appeared" in err
    assert not (tmp_path / "a.json").exists()


def test_the_whole_team_in_one_process_runs_on_the_in_process_bus(tmp_path: Path) -> None:
    lab = _lab(tmp_path, backend="inproc")
    p = _agent("--config", str(lab), "--duration", "0.3", "--out", str(tmp_path / "all.json"))
    _, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    got = json.loads((tmp_path / "all.json").read_text())
    assert got["robots"] == [1, 2, 3, 4] and got["ticks"] == 30 and len(got["digest"]) == 4
