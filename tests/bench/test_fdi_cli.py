"""bench/fdi.py: arguments, the table, --out and --from, without running missions."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import pytest

from bench import fdi
from bench.fdi_stats import RobotTrace, RunResult, check_targets, summarise
from sim_robot.campaign import generate_campaign


def _campaign() -> tuple[list[Any], list[RunResult]]:
    specs = generate_campaign(2, 4, 2)
    results = []
    for s in specs:
        traces = {r: RobotTrace(r) for r in s.robots}
        if s.fault is not None:
            traces[s.fault.robot] = RobotTrace(s.fault.robot, detections=[s.fault.onset_s + 0.05],
                                               isolations=[(s.fault.onset_s + 0.09, s.fault.wheel)],
                                               zeta_hat=s.fault.zeta + 0.01)
        results.append(RunResult(s.index, s.kind, ok=True, duration_s=s.duration_s, robots=traces))
    results[-1] = RunResult(specs[-1].index, "free", ok=False, error="RuntimeError: boom (mission 5, free)")
    return specs, results


def _figures(specs: list[Any], results: list[RunResult]) -> dict[str, Any]:
    f = summarise(zip(specs, results, strict=True))
    return {"benchmark": "fdi", **f, "targets": check_targets(f), "seed": 2, "workers": 2,
            "config": "host/demo.yaml", "overrides": [], "perturb_faulty": False, "wall_time_s": 12.0,
            "mission_cpu_s": 20.0, "simulated_s": 100.0,
            "reference": {"before": {"reference_ms": 400.0, "reference_min_ms": 390.0, "repeats": 3},
                          "after": {"reference_ms": 410.0, "reference_min_ms": 395.0, "repeats": 3}},
            "python": "3.11", "machine": "x86_64"}


@pytest.mark.parametrize("argv", [
    ["--runs-faulty", "-1"],
    ["--runs-faulty", "0", "--runs-free", "0"],
    ["--workers", "0"],
    ["--seed", "-3"],
    ["--set", "novalue"],
    ["--out", "results.txt"],
    ["--config", "/nonexistent/lab.yaml"],
    ["--only", "a,b"],
])
def test_bad_arguments_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        fdi.main(argv)
    assert exc.value.code == 2
    assert "error" in capsys.readouterr().err


def test_bad_configuration_is_refused_before_any_mission(capsys: pytest.CaptureFixture[str]) -> None:
    assert fdi.main(["--runs-faulty", "1", "--runs-free", "0",
                     "--set", "controller.estimator.ekf.r_xy=-1"]) == 2
    err = capsys.readouterr().err
    assert "r_xy" in err and "missions on" not in err
    assert fdi.main(["--runs-faulty", "1", "--runs-free", "0", "--only", "5"]) == 2


def test_table_shows_figures_targets_and_failures(capsys: pytest.CaptureFixture[str]) -> None:
    specs, results = _campaign()
    fdi.print_table(_figures(specs, results))
    out = capsys.readouterr().out
    assert "abrupt zeta>=0.25: detection p50 (ms)" in out and "pass" in out
    assert "FAILED mission 5 (free): RuntimeError: boom" in out
    assert "reference workload: 400 ms before, 410 ms after" in out


def test_out_csv_and_json_then_from(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    specs, results = _campaign()
    figures = _figures(specs, results)
    fdi.write_out(tmp_path / "r.csv", specs, results, figures)
    rows = list(csv.DictReader((tmp_path / "r.csv").open()))
    assert len(rows) == len(specs) and rows[0]["index"] == "0"
    faulty = [r for r in rows if r["kind"] != "free"]
    assert all(float(r["detection_latency_ms"]) == pytest.approx(50.0) for r in faulty)
    assert rows[-1]["ok"] == "False" and "boom" in rows[-1]["error"]
    fdi.write_out(tmp_path / "r.json", specs, results, figures)
    assert not list(tmp_path.glob("*.tmp"))
    assert fdi.main(["--from", str(tmp_path / "r.json"), "--json"]) == 1  # a mission had failed
    again = json.loads(capsys.readouterr().out)
    for key in ("detection_latency_ms", "isolation_accuracy", "zeta_error", "false_alarms", "faulty_runs",
                "fault_free_runs"):
        assert again[key] == figures[key]
    (tmp_path / "bad.json").write_text("{}")
    assert fdi.main(["--from", str(tmp_path / "bad.json")]) == 2
