"""bench/demo_parts.py on a short demo: every row is there with its figures, and a fast path whose
results differ from its plain reference is refused (no figure for it)."""

from __future__ import annotations

import json

import pytest

import host.runtime.mission_record as mission_record
from bench.demo_parts import main


def test_the_rows_and_their_figures(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--duration", "0.3", "--rounds", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["rows"]) == {"odometry", "formation_error", "figures_finish"}
    for row in out["rows"].values():
        assert row["plain_cpu_s"] > 0 and row["fast_cpu_s"] > 0 and row["calls"] >= 1
        assert row["ratio"] == pytest.approx(row["plain_cpu_s"] / row["fast_cpu_s"])
    assert out["rows"]["odometry"]["calls"] > 40  # ~8 TELEMETRY + POSE per 10 ms tick
    assert out["reference"]["before"]["reference_ms"] > 0


def test_a_fast_path_that_differs_gets_no_figure(monkeypatch: pytest.MonkeyPatch) -> None:
    plain = mission_record.formation_error
    monkeypatch.setattr(mission_record, "formation_error", lambda *a: plain(*a) + 1e-12)
    with pytest.raises(SystemExit, match="formation_error: the fast path's results differ"):
        main(["--duration", "0.3", "--rounds", "1", "--json"])
