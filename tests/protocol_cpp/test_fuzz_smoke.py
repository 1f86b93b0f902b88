"""The libFuzzer targets for the C++ stream decoder build, run clean, and catch a planted bug.

Each target (raw byte stream, structure-aware frame records) is built with clang++ under ASan and
UBSan by protocol/fuzz/build.sh and run for a fixed number of inputs (-runs, with a fixed -seed)
from the seed corpus that protocol.fuzz.make_corpus derives from the golden vectors.  The long,
time-bounded run is protocol/fuzz/run.sh, which CI calls.  To show that the harness's invariant
checks can fail, the same targets are built against a copy of the header whose COMMAND decoder
forgets the lower bound of expiry_ms, and must crash on the seeds.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest
from cpp_build import CPP_DIR, FUZZ_DIR, ROOT

from protocol.fuzz.make_corpus import write

MODES = ("raw", "structured")
RUNS = 2000


@pytest.fixture(scope="module")
def seeds(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("fuzz_seeds")
    counts = write(out)
    valid = json.loads((ROOT / "protocol" / "vectors" / "valid.json").read_text())["vectors"]
    invalid = json.loads((ROOT / "protocol" / "vectors" / "invalid.json").read_text())["vectors"]
    n_serial = sum(v["leg"] == "serial" for v in valid)
    n_invalid_serial = sum(v["leg"] == "serial" for v in invalid)
    # raw: every vector once plus the concatenation; structured: every serial vector plus it
    assert counts == {"raw": len(valid) + len(invalid) + 1, "structured": n_serial + n_invalid_serial + 1}
    return out


def _build(out: Path, header_dir: Path) -> None:
    proc = subprocess.run(
        ["bash", str(FUZZ_DIR / "build.sh"), str(out), str(header_dir)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stderr == "", proc.stderr  # -Werror, and not even a note


@pytest.fixture(scope="module")
def fuzzers(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("fuzz_build")
    _build(out, CPP_DIR)
    return out


def _run(exe: Path, corpus: Path, seeds: Path, artifacts: Path) -> subprocess.CompletedProcess[str]:
    corpus.mkdir(exist_ok=True)
    artifacts.mkdir(exist_ok=True)
    return subprocess.run(
        [
            str(exe),
            f"-runs={RUNS}",
            "-seed=1",
            "-max_len=1024",
            "-timeout=10",
            f"-artifact_prefix={artifacts}/",
            str(corpus),
            str(seeds),
        ],
        capture_output=True,
        text=True,
        check=False,
    )


@pytest.mark.parametrize("mode", MODES)
def test_fuzzer_runs_clean_from_the_vector_seeds(
    mode: str, fuzzers: Path, seeds: Path, tmp_path: Path
) -> None:
    proc = _run(fuzzers / f"fuzz_frame_decoder_{mode}", tmp_path / "corpus", seeds / mode, tmp_path / "art")
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert f"Done {RUNS} runs" in proc.stderr
    assert list((tmp_path / "art").iterdir()) == []  # no crash, leak or timeout artifact


@pytest.fixture(scope="module")
def broken_fuzzers(tmp_path_factory: pytest.TempPathFactory) -> Path:
    header = (CPP_DIR / "daftc_protocol.h").read_text()
    good = "if (m.expiry_ms < 1u || m.expiry_ms > 1000u) return STATUS_ERR_RANGE;"
    assert good in header
    broken_dir = tmp_path_factory.mktemp("broken_header")
    (broken_dir / "daftc_protocol.h").write_text(
        header.replace(good, "if (m.expiry_ms > 1000u) return STATUS_ERR_RANGE;")
    )
    out = tmp_path_factory.mktemp("broken_fuzz_build")
    _build(out, broken_dir)
    return out


@pytest.mark.parametrize("mode", MODES)
def test_fuzzer_catches_a_planted_range_bug(
    mode: str, broken_fuzzers: Path, seeds: Path, tmp_path: Path
) -> None:
    proc = _run(
        broken_fuzzers / f"fuzz_frame_decoder_{mode}", tmp_path / "corpus", seeds / mode, tmp_path / "art"
    )
    assert proc.returncode != 0
    assert "deadly signal" in proc.stderr or "ERROR: libFuzzer" in proc.stderr
    assert len(list((tmp_path / "art").glob("crash-*"))) == 1
