"""The run log written by a child process: the same file as in-process, and safe when either side dies."""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap.reader import make_reader

from host.runtime.runlog import RunLogError, RunLogReader, RunLogWriter, read_log, read_metadata
from host.runtime.runlog_process import RunLogProcess


def _fill(log: RunLogWriter | RunLogProcess, ticks: int) -> None:
    for k in range(ticks):
        t = k * 0.01
        log.write("/tick", t, {"k": k})
        log.write("/estimate", t, {"k": k, "zeta": 0.1 * k + 1e-17 * k, "p": [1 / (k + 3), 0.5]})
        if k % 7 == 0:
            log.write("/event", t, {"kind": "note", "text": f"tick {k} \u03b6"})
        log.sync()


def _finished(path: Path) -> bool:
    with open(path, "rb") as f:
        return make_reader(f).get_summary() is not None


def test_the_child_writes_the_same_records_as_the_in_process_writer(tmp_path: Path) -> None:
    meta = {"scenario": "partial_fault", "robots": "1,2,3,4"}
    with RunLogWriter(tmp_path / "a.mcap", 0.5, metadata=meta) as a:
        _fill(a, 300)
    with RunLogProcess(tmp_path / "b.mcap", 0.5, metadata=meta) as b:
        _fill(b, 300)
    assert b.records == 300 * 2 + 43
    assert list(read_log(tmp_path / "b.mcap")) == list(read_log(tmp_path / "a.mcap"))
    assert read_metadata(tmp_path / "b.mcap") == meta
    assert _finished(tmp_path / "b.mcap")
    reader = RunLogReader(tmp_path / "b.mcap")
    assert sum(1 for _ in reader) == b.records and reader.finished and reader.data_crc_checked


def test_a_parent_that_dies_leaves_a_finished_file_with_everything_synced(tmp_path: Path) -> None:
    path = tmp_path / "crash.mcap"
    log = RunLogProcess(path, 1.0)
    _fill(log, 250)
    log.write("/tick", 2.5, {"k": 250})  # queued, never synced: the one record a crash may lose
    assert log._proc.stdin is not None
    log._proc.stdin.close()  # what the kernel does when the parent dies, however it dies
    assert log._proc.wait(timeout=60) == 0
    ticks = [rec["k"] for topic, _, rec in read_log(path) if topic == "/tick"]
    assert ticks == list(range(250))
    assert _finished(path)


def test_a_file_that_cannot_be_created_is_reported_at_once(tmp_path: Path) -> None:
    with pytest.raises(RunLogError, match=r"did not start: .*cannot create the log"):
        RunLogProcess(tmp_path / "no" / "such" / "dir" / "log.mcap")


def test_a_writer_that_died_makes_the_next_sync_fail_clearly(tmp_path: Path) -> None:
    log = RunLogProcess(tmp_path / "x.mcap")
    log._proc.kill()
    log._proc.wait()
    log.write("/tick", 0.0, {"k": 0})
    with pytest.raises(RunLogError, match="the log writer stopped"):
        log.sync()
