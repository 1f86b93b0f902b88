"""The gateway's serial input path as a libFuzzer target: builds, and survives a fixed run."""

from __future__ import annotations

import subprocess
from pathlib import Path

from fw_build import FUZZER, make


def test_fuzzer_fixed_run(tmp_path: Path) -> None:
    proc = make("fuzz")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    run = subprocess.run(
        [str(FUZZER), "-runs=1500", "-seed=1", "-max_len=512", f"-artifact_prefix={tmp_path}/",
         str(corpus)],
        capture_output=True, text=True, timeout=300, check=False,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    assert "Done 1500 runs" in run.stderr
    assert not list(tmp_path.glob("crash-*"))
