"""``daftc demo``, ``daftc plot`` and ``daftc replay`` end to end on a short run."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from host.cli import main
from host.plots import FIGURES

SUMMARY_KEYS = {"scenario", "completed", "robots", "team", "loop"}
ROBOT_KEYS = {"id", "fault_detected_at_s", "isolated", "zeta_hat", "severity", "excluded"}


def test_demo_writes_log_figures_and_summary(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "demo"
    assert main(["demo", "--scenario", "fault_free", "--duration", "3", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) >= SUMMARY_KEYS
    assert summary["scenario"] == "fault_free" and summary["completed"] is True
    assert [r["id"] for r in summary["robots"]] == [1, 2, 3, 4]
    assert all(set(r) >= ROBOT_KEYS and r["severity"] == "healthy" for r in summary["robots"])
    assert set(summary["team"]) == {"formation_error_rms_m", "formation_error_max_m",
                                    "formation_error_from_s"}
    assert summary["loop"]["ticks"] == 300
    for name in FIGURES:
        png = out / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    printed = capsys.readouterr().out
    assert "scenario fault_free: outcome completed (exit 0)" in printed
    assert summary["outcome"] == "completed" and summary["reasons"] == []

    assert main(["replay", str(out / "log.mcap")]) == 0
    assert "bit-exact" in capsys.readouterr().out
    figs = tmp_path / "figs"
    assert main(["plot", str(out / "log.mcap"), "--out", str(figs)]) == 0
    assert sorted(p.stem for p in figs.glob("*.png")) == sorted(FIGURES)


def test_replay_detects_a_tampered_log(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from host.runtime.runlog import RunLogWriter, read_log

    out = tmp_path / "demo"
    assert main(["demo", "--scenario", "fault_free", "--duration", "1", "--no-plots", "--out", str(out)]) == 0
    records = list(read_log(out / "log.mcap"))
    tampered = tmp_path / "tampered.mcap"
    with RunLogWriter(tampered) as log:
        for topic, t, rec in records:
            if topic == "/estimate" and rec["k"] == 50 and rec["robot"] == 3:
                rec = {**rec, "p": [rec["p"][0] - 1e-12, *rec["p"][1:]]}  # one value, one ulp-ish off
            log.write(topic, t, rec)
    capsys.readouterr()
    assert main(["replay", str(tampered)]) == 1
    assert "tick 50 robot 3 p: recorded" in capsys.readouterr().out


def test_unknown_scenario_is_a_clear_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--scenario", "no_such_thing", "--no-plots"]) == 2
    assert "not a shipped scenario" in capsys.readouterr().err


def test_a_wall_clock_summary_shows_the_real_time_settings_and_slow_ticks(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from host.cli_mission import _print_summary

    loop = {"ticks": 6000, "overruns": 1, "tick_compute_p50_ms": 1.1, "tick_compute_p99_ms": 2.0,
            "clock": "wall", "skipped_slots": 0,
            "realtime": {"priority": 50, "cpus": [1], "memory_locked": True, "warnings": []},
            "slow_ticks": [{"k": 436, "ms": 16.9, "missed": 0, "cpu_ms": 3.2, "wait_ms": 0.0,
                            "lost_ms": 13.7, "minor_faults": 0, "major_faults": 0}]}
    team = {"formation_error_rms_m": 0.002, "formation_error_max_m": 0.009}
    _print_summary({"scenario": "", "completed": True, "robots": [], "team": team, "loop": loop}, None)
    out = capsys.readouterr().out
    assert "loop: SCHED_FIFO 50, CPUs [1], memory locked; 0 deadlines skipped" in out
    assert "slow tick 436: 16.9 ms: CPU 3.2 ms, waited 0.0 ms, lost 13.7 ms, 0 page faults" in out
