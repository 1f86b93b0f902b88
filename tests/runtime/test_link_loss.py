"""The gateway link lost mid-mission: E-STOP attempted, LINK LOST shown, an honest outcome.

In simulated lockstep time against the in-process emulator, through ``cut://`` (tests/runtime/
link_faults.py): the line goes silent, or the device vanishes, at t = 5 s of the simulated clock.
"""

from __future__ import annotations

import itertools
import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from host.cli import main
from host.cli_mission import DEMO_CONFIG
from host.config import parse_lab_config
from host.replay import replay
from host.runtime.mission import Mission, MissionOptions
from host.runtime.outcome import EXIT_CODES
from tests.runtime.link_faults import install

TEXT = DEMO_CONFIG.read_text()
CFG = parse_lab_config(TEXT, str(DEMO_CONFIG))
RESUME = replace(CFG, gateway=replace(CFG.gateway, on_link_loss="resume"))
SPEED = CFG.controller.trajectory.speed  # m/s, the reference's
R_WHEEL = 0.033  # the emulator's wheel radius (sim_robot's default robot), m


@pytest.mark.parametrize("mode", ["silent", "closed"])
def test_a_vanished_gateway_aborts_the_mission_with_estop_attempted(
    mode: str, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    install(monkeypatch, start=5.0, mode=mode)
    lines: list[str] = []
    m = Mission(MissionOptions(CFG, "cut://fault_free", config_text=TEXT, duration_s=10.0,
                               log_path=tmp_path / "log.mcap",
                               on_progress=lambda t, text: lines.append(text)))
    gateway = m.transport.gateway  # type: ignore[attr-defined]
    s = m.run().summary
    assert s["outcome"] == "aborted" and s["completed"] is False
    assert [r["code"] for r in s["reasons"]] == ["link_lost"]
    (loss,) = s["link"]["losses"]
    silence = CFG.gateway.silence_ticks * CFG.loop.period_s
    # detected within the bound: at once when the device fails, after silence_ticks when it is mute
    assert 4.9 < loss["detected_s"] <= 5.0 + silence + 0.03
    assert loss["end_s"] is None and loss["robots_stopped_by_s"] <= loss["detected_s"] + 0.1 + 1e-9
    assert s["loop"]["ticks"] == round(loss["detected_s"] / 0.01) + 1  # the mission ended there
    attempts = s["link"]["estop_attempts"]
    assert attempts[0]["t"] == loss["detected_s"]  # E-STOP attempted at once ...
    if mode == "closed":
        assert not attempts[0]["ok"] and "Input/output error" in str(attempts[0]["detail"])
    assert any("LINK LOST" in text for text in lines)  # ... and the live line says so
    assert "link up" not in lines[-1] and "100%" not in lines[-1]
    # whatever the E-STOP did, every robot's failsafe stops it once its last command expired
    gateway.advance_to(round((m.clock.now() + 0.15) * 1e6))
    assert all(gateway.robots[r].firmware.duties() == (0.0, 0.0) for r in (1, 2, 3, 4))
    result = replay(tmp_path / "log.mcap")  # an aborted run's log replays too
    assert result.ticks == s["loop"]["ticks"] and result.exact, result.mismatches


def test_daftc_run_exits_non_zero_and_says_link_lost(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    install(monkeypatch, start=2.0, mode="silent")
    cfg = tmp_path / "lab.yaml"
    cfg.write_text(TEXT)
    out = tmp_path / "out"
    rc = main(["run", "--config", str(cfg), "--port", "cut://fault_free", "--clock", "lockstep",
               "--duration", "6", "--out", str(out), "--no-plots"])
    assert rc == EXIT_CODES["aborted"] != 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"] == "aborted" and summary["reasons"][0]["code"] == "link_lost"
    printed = capsys.readouterr().out
    assert "outcome aborted" in printed and "LINK LOST" in printed
    assert "link: 1 loss(es), 0 reconnect(s)" in printed


def _speeds(gateway: Any) -> dict[int, float]:
    out = {}
    for r in (1, 2, 3, 4):
        st = gateway.robots[r].state
        out[r] = abs(R_WHEEL * (st.omega_r + st.omega_l) / 2)
    return out


def test_resume_after_an_outage_rearms_rebases_and_does_not_sprint(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # the device is gone from 5 s to 9 s: every reopen fails at once, so the ticks run on meanwhile
    # (a reference that ran on with them is what made the robots sprint at duty 255 afterwards)
    install(monkeypatch, start=5.0, end=9.0, mode="closed")
    log = tmp_path / "log.mcap"
    m = Mission(MissionOptions(RESUME, "cut://fault_free", config_text=TEXT, duration_s=20.0,
                               log_path=log, reconnect_interval_s=0.5))
    gateway = m.transport.gateway  # type: ignore[attr-defined]
    duties: list[dict[int, tuple[int, int]]] = []
    speeds: list[tuple[float, dict[int, float]]] = []
    record_tick = m.record.tick

    def tick(k: int, t: float, cmds: list[Any]) -> None:
        duties.append({c.robot: (c.duty_right, c.duty_left) for c in cmds})
        speeds.append((t, _speeds(gateway)))
        record_tick(k, t, cmds)

    m.record.tick = tick  # type: ignore[method-assign]
    s = m.run().summary
    codes = [r["code"] for r in s["reasons"]]
    assert s["outcome"] == "degraded" and "link_lost" in codes
    assert set(codes) <= {"link_lost", "deadlines_skipped"}
    # the successful reconnect's handshake waits in simulated time: the deadline(s) it covered are skipped
    assert s["loop"]["ticks"] + s["loop"]["skipped_slots"] == 2000 and s["loop"]["skipped_slots"] <= 5
    assert s["link"]["reconnects"] == 1
    assert sum(e["kind"] == "reconnect_failed" for e in m.events) == 8  # every 0.5 s from 5.0 s
    (loss,) = s["link"]["losses"]
    assert 9.0 <= loss["end_s"] <= 9.6
    resumed = [e for e in m.events if e["kind"] == "resumed"]
    assert len(resumed) == 1 and resumed[0]["t"] < loss["end_s"] + 0.5
    # the robots stood still while the link was lost ...
    assert all(max(v.values()) < 1e-3 for t, v in speeds if loss["detected_s"] + 0.3 < t < loss["end_s"])
    # ... no duty moved by more than the rate limit in one tick, except braking towards 0 ...
    step = CFG.controller.smc.max_duty_step
    for a, b in itertools.pairwise(duties):
        for r in a:
            for was, now in zip(a[r], b[r], strict=True):
                assert min(0, was - step) <= now <= max(0, was + step), (r, was, now)
    # ... and after the resume nobody sprints to catch up: no saturated duty, and no robot faster
    # than it is when the mission starts from rest (the reference starts at full speed: the
    # robots overshoot it to about 1.45 x while they catch up with its first 0.3 s)
    after = [d for (t, _), d in zip(speeds, duties, strict=True) if t > resumed[0]["t"]]
    assert max(max(abs(v) for pair in d.values() for v in pair) for d in after) < 255
    start_peak = max(max(v.values()) for t, v in speeds if t < 2.0)
    resume_peak = max(max(v.values()) for t, v in speeds if t > resumed[0]["t"])
    assert resume_peak < min(1.1 * start_peak, 1.6 * SPEED)
    assert s["team"]["formation_error_max_m"] < 0.05
    assert all(r["fault_detected_at_s"] is None for r in s["robots"])  # an outage is not a fault
    result = replay(log)  # the hold and the re-base are in the log: replay does the same
    assert result.ticks == s["loop"]["ticks"] and result.exact, result.mismatches
