"""firmware/fuzz/run_fuzz.sh: one summary line on success, the log's tail on failure."""

from __future__ import annotations

import subprocess

from fw_build import BUILD, FIRMWARE

SCRIPT = FIRMWARE / "fuzz" / "run_fuzz.sh"
LOG = BUILD / "fuzz" / "fuzz.log"


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["sh", str(SCRIPT), *args], capture_output=True, text=True, timeout=600,
                          check=False)


def test_success_prints_one_summary_line_and_keeps_the_log() -> None:
    run = _run("1", "-runs=300", "-seed=1")
    assert run.returncode == 0, run.stdout + run.stderr
    lines = run.stdout.splitlines()
    assert len(lines) == 1, run.stdout
    assert lines[0].startswith("fuzz_gateway_serial: exit 0, 300 runs"), lines[0]
    assert "cov: " in lines[0] and "cov: ?" not in lines[0]
    assert run.stderr == ""
    assert "Done 300 runs" in LOG.read_text()


def test_failure_shows_the_log_tail_and_fails() -> None:
    run = _run("1", "-dict=/nonexistent/daftc.dict")  # libFuzzer refuses a missing dictionary
    assert run.returncode != 0
    assert run.stdout.startswith(f"fuzz_gateway_serial: exit {run.returncode}")
    assert "FAILED" in run.stderr and "ParseDictionaryFile: file does not exist" in run.stderr, run.stderr
