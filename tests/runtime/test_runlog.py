"""The MCAP run log: exact round trip, incremental flushing, crash tolerance, clear errors."""

from pathlib import Path

import pytest

from host.runtime.runlog import (
    RunLogError,
    RunLogReader,
    RunLogTruncatedError,
    RunLogWriter,
    read_log,
    read_metadata,
)


def test_records_round_trip_exactly(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    values = [0.1 * i + 1e-17 * i for i in range(200)]
    with RunLogWriter(path, metadata={"scenario": "x"}) as log:
        for i, v in enumerate(values):
            log.write("/estimate", i * 0.01, {"k": i, "zeta": v, "p": [v, 1 - v]})
            log.write("/tick", i * 0.01, {"k": i})
    got = [(topic, rec) for topic, _, rec in read_log(path)]
    est = [rec for topic, rec in got if topic == "/estimate"]
    assert [r["zeta"] for r in est] == values  # floats bit-exact through JSON
    assert len(got) == 400
    assert read_metadata(path) == {"scenario": "x"}


def test_a_crashed_run_loses_at_most_the_last_second(tmp_path: Path) -> None:
    path = tmp_path / "crash.mcap"
    log = RunLogWriter(path, flush_every_s=1.0)
    for i in range(1000):  # 10 s of 100 Hz records; then the process "dies": no close()
        log.write("/tick", i * 0.01, {"k": i})
    got = [rec["k"] for _, _, rec in read_log(path, allow_truncated=True)]
    assert got == list(range(len(got)))
    assert got[-1] >= 999 - 100
    with pytest.raises(RunLogTruncatedError, match=r"cut short at byte \d+ of \d+"):
        list(read_log(path))  # by default an unfinished file is an error, after its last record
    reader = RunLogReader(path)
    assert [rec["k"] for _, _, rec in reader] == got
    assert not reader.finished and reader.cut is not None and reader.cut.offset == path.stat().st_size


def test_unreadable_files_are_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(RunLogError, match="cannot open"):
        list(read_log(tmp_path / "missing.mcap"))
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"this is not mcap")
    with pytest.raises(RunLogError, match="not an MCAP log"):
        list(read_log(bad))
    with pytest.raises(RunLogError, match="cannot create"):
        RunLogWriter(tmp_path / "no" / "such" / "dir.mcap")
