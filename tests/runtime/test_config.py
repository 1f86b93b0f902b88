"""The lab configuration: the shipped file is valid; every bad value names its line and key."""

from pathlib import Path

import pytest

from host.cli import main
from host.config import LabConfigError, load_lab_config, parse_lab_config

ROOT = Path(__file__).resolve().parents[2]


def test_the_shipped_lab_file_is_valid_and_matches_the_paper() -> None:
    cfg = load_lab_config(ROOT / "configs" / "lab4.yaml")
    assert cfg.robots == (1, 2, 3, 4)
    assert cfg.loop.period_s == 0.01
    assert cfg.controller.estimator.severity.severe_threshold == 0.65
    assert cfg.controller.graph.edges[0] == (1, 2, 1.0)
    assert cfg.radio_settings().tick_us == 10_000


@pytest.mark.parametrize(
    ("text", "line", "key", "words"),
    [
        ("robots: [1, 2]\nloop:\n  period_s: 5\n", 3, "loop.period_s", "must lie in"),
        ("robots: [1]\ngateway:\n  radio:\n    channel: 200\n", 4, "gateway.radio.channel", "0..125"),
        ("robots: [1]\ncontroller:\n  smc:\n    K: 20\n    bogus: 2\n", 5, "controller.smc.bogus",
         "unknown key"),
        ("robots: [1]\nloop:\n  period_s: fast\n", 3, "loop.period_s", "expected a number"),
        ("robots: [1]\ncontroller:\n  estimator:\n    hypothesis:\n      detect_probability: 2\n", 5,
         "hypothesis.detect_probability", "[0.5, 1)"),
        ("robots: [1, 1]\n", 1, "robots", "distinct"),
        ("robots: [1]\nloop:\n  realtime:\n    priority: 120\n", 4, "loop.realtime.priority", "0..99"),
        ("robots: [1]\nloop:\n  realtime:\n    cpus: 0\n", 4, "loop.realtime.cpus", "expected a list"),
        ("robots: [1]\nspeed: 3\n", 2, "speed", "unknown key"),
        ("robots: [1\n", 2, "(file)", "not valid YAML"),
        ("- 1\n- 2\n", 1, "(file)", "mapping"),
    ],
)
def test_errors_name_the_line_and_the_key(text: str, line: int, key: str, words: str) -> None:
    with pytest.raises(LabConfigError) as info:
        parse_lab_config(text, "lab.yaml")
    err = info.value
    assert (err.line, err.key) == (line, key)
    assert str(err).startswith(f"lab.yaml:{line}: {key}: ") and words in str(err)


def test_config_check_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["config", "check", str(ROOT / "configs" / "lab4.yaml")]) == 0
    assert "OK" in capsys.readouterr().out
    bad = tmp_path / "bad.yaml"
    bad.write_text("robots: [1]\nloop:\n  command_expiry_ms: 0\n")
    assert main(["config", "check", str(bad)]) == 2
    assert f"{bad}:3: loop.command_expiry_ms: must lie in 1..1000" in capsys.readouterr().err
    assert main(["config", "check", str(tmp_path / "missing.yaml")]) == 2
    assert "cannot read" in capsys.readouterr().err
