"""``daftc check`` and ``daftc run``'s pre-arm checks from the command line: exit codes, the refusal
to start, --skip-checks recorded, and config errors naming file, line and key."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from host.cli import main
from host.config import LabConfigError, parse_lab_config


def _lab(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "lab.yaml"
    p.write_text(text, encoding="utf-8")
    return p


def test_check_exits_0_on_a_healthy_team_and_1_on_a_defect(tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    lab = _lab(tmp_path, "robots: [1, 2, 3, 4]\n")
    assert main(["check", "--config", str(lab), "--port", "sim://bringup/healthy",
                 "--only", "answers,battery"]) == 0
    out = capsys.readouterr().out
    assert out.count("PASS") == 8 and "all checks passed" in out
    assert main(["check", "--config", str(lab), "--port", "sim://bringup/reversed_motor", "--json"]) == 1
    out = capsys.readouterr().out
    lines = out.splitlines()
    failed = [line for line in lines if " FAIL " in line]
    assert len(failed) == 1 and failed[0].startswith("robot 2   wheels")
    verdicts = json.loads(lines[-1])
    assert verdicts["ok"] is False
    assert next(r for r in verdicts["results"] if not r["ok"])["robot"] == 2


def test_check_help_and_a_bad_only_list(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as done:
        main(["check", "--help"])
    assert done.value.code == 0
    assert "swapped or reversed" in capsys.readouterr().out
    with pytest.raises(SystemExit) as done:
        main(["check", "--config", "x.yaml", "--only", "wheels,brakes"])
    assert done.value.code == 2
    assert "brakes" in capsys.readouterr().err


@pytest.mark.parametrize(("text", "line", "key", "words"), [
    ("robots: [1]\nchecks:\n  min_battery_v: 20\n", 3, "checks.min_battery_v", "12.75"),
    ("robots: [1]\nchecks:\n  before_run: [answers, brakes]\n", 3, "checks.before_run[1]",
     "'brakes' is not a check"),
    ("robots: [1]\nchecks:\n  gravity_axis: z\n", 3, "checks.gravity_axis", "+z"),
    ("robots: [1]\nchecks:\n  build_id: 12\n", 3, "checks.build_id", "string"),
    ("robots: [1]\nchecks:\n  build_id: 'xyz'\n", 3, "checks.build_id", "8 hex digits"),
    ("robots: [1]\nchecks:\n  spin_dutty: 0.2\n", 3, "checks.spin_dutty", "spin_duty"),
])
def test_bad_checks_settings_name_the_line_and_key(text: str, line: int, key: str, words: str) -> None:
    with pytest.raises(LabConfigError) as err:
        parse_lab_config(text, "lab.yaml")
    assert err.value.line == line and f"lab.yaml:{line}: {key}:" in str(err.value), str(err.value)
    assert words in str(err.value), str(err.value)


def test_run_refuses_to_start_naming_the_check_and_robot(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    lab = _lab(tmp_path, "robots: [1, 2, 3, 4]\nloop: {duration_s: 0.2}\n")
    out = tmp_path / "out"
    code = main(["run", "--config", str(lab), "--port", "sim://bringup/low_battery", "--out", str(out)])
    assert code == 2
    err = capsys.readouterr().err
    assert "refused to start: robot 3   battery" in err and "5.20 V, below 5.50 V" in err
    assert not out.exists()  # nothing written


def test_run_with_skip_checks_arms_and_records_it(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    lab = _lab(tmp_path, "robots: [1, 2, 3, 4]\nloop: {duration_s: 0.2}\n")
    out = tmp_path / "out"
    code = main(["run", "--config", str(lab), "--port", "sim://bringup/low_battery", "--out", str(out),
                 "--no-plots", "--skip-checks"])
    assert code in (0, 1)  # ran (a 0.2 s mission may be degraded by its start), not refused
    assert "pre-arm checks skipped (--skip-checks)" in capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["checks"]["skipped"] is True and summary["checks"]["text"] == "skipped (--skip-checks)"
    from host.runtime.runlog import read_metadata

    assert read_metadata(out / "log.mcap").get("checks") == "skipped (--skip-checks)"


def test_run_passes_its_checks_and_records_which(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    lab = _lab(tmp_path, "robots: [1, 2, 3, 4]\nloop: {duration_s: 0.2}\n"
                         "checks: {before_run: [answers, battery]}\n")
    out = tmp_path / "out"
    code = main(["run", "--config", str(lab), "--port", "sim://bringup/reversed_motor", "--out", str(out),
                 "--no-plots"])
    assert code in (0, 1)
    assert "pre-arm checks: answers, battery" in capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["checks"]["ok"] is True and summary["checks"]["ran"] == ["answers", "battery"]


def test_run_refuses_a_wheel_defect_when_wheels_are_configured(tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    lab = _lab(tmp_path, "robots: [1, 2, 3, 4]\nchecks: {before_run: [answers, wheels]}\n")
    assert main(["run", "--config", str(lab), "--port", "sim://bringup/swapped_motors"]) == 2
    err = capsys.readouterr().err
    assert "robot 3   wheels" in err and "motor connectors crossed" in err
