"""firmware/fuzz/run_fuzz.sh: one summary line on success, the log's tail on failure."""

from __future__ import annotations

import subprocess

from fw_build import BUILD, FIRMWARE

SCRIPT = FIRMWARE / "fuzz" / "run_fuzz.sh"
LOG = BUILD / "fuzz" / "fuzz.log"


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["sh", str(SCRIPT), *args], capture_output=True, text=True, timeout=600,
                          check=False)


TARGETS = ["fuzz_gateway_serial", "fuzz_robot_radio", "fuzz_auth_structured", "fuzz_gateway_radio",
           "fuzz_robot_v2_auth", "fuzz_gateway_v2_radio"]


def test_success_prints_one_summary_line_per_target_and_keeps_the_logs() -> None:
    run = _run("60", "-runs=300", "-seed=1")  # -runs ends it; the time is only a bound (load)
    assert run.returncode == 0, run.stdout + run.stderr
    lines = run.stdout.splitlines()
    assert len(lines) == len(TARGETS), run.stdout
    for target, line in zip(TARGETS, lines, strict=True):
        assert line.startswith(f"{target}: exit 0, 300 runs"), line
        assert "cov: " in line and "cov: ?" not in line
    assert run.stderr == ""
    assert "Done 300 runs" in LOG.read_text()
    for target in TARGETS[1:]:
        assert "Done 300 runs" in (BUILD / "fuzz" / f"{target}.log").read_text()


def test_failure_shows_the_log_tail_and_fails() -> None:
    run = _run("1", "-dict=/nonexistent/daftc.dict")  # libFuzzer refuses a missing dictionary
    assert run.returncode != 0
    assert run.stdout.startswith(f"fuzz_gateway_serial: exit {run.returncode}")
    assert "FAILED" in run.stderr and "ParseDictionaryFile: file does not exist" in run.stderr, run.stderr
