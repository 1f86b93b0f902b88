"""``daftc replay`` on whole, cut-short, summary-less, gappy and hostile logs: it says how many of
the mission's ticks it covered, and only a complete log replayed bit-exactly exits 0."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from mcap.records import Chunk
from mcap.stream_reader import StreamReader
from runlog_samples import mission_log

from host.cli import main
from host.replay import ReplayError, describe, planned_ticks, replay
from host.runtime.runlog import RunLogWriter, read_log

Records = list[tuple[str, float, dict[str, Any]]]


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Records]:
    path = mission_log(tmp_path_factory.mktemp("replay") / "log.mcap", duration_s=0.3, flush_every_s=0.1)
    return path, list(read_log(path))


def _rewrite(records: Records, path: Path, keep: Callable[[str, float, dict[str, Any]], bool],
             change: Callable[[str, dict[str, Any]], dict[str, Any]] = lambda topic, rec: rec) -> Path:
    with RunLogWriter(path, flush_every_s=0.1) as out:
        for topic, t, rec in records:
            if keep(topic, t, rec):
                out.write(topic, t, change(topic, rec))
    return path


def test_planned_ticks_follow_the_mission_loop() -> None:
    assert [planned_ticks(d, 0.01) for d in (60.0, 3.0, 0.3, 0.015, 0.005)] == [6000, 300, 30, 2, 1]
    assert planned_ticks(1.0, 0.02) == 50


def test_a_whole_log_replays_bit_exactly_and_says_so(
    log: tuple[Path, Records], capsys: pytest.CaptureFixture[str]
) -> None:
    path, _ = log
    result = replay(path)
    assert (result.ticks, result.planned_ticks, result.ran_ticks) == (30, 30, 30)
    assert result.full and result.exact and result.complete and result.incomplete == []
    assert main(["replay", str(path)]) == 0
    out = capsys.readouterr().out
    assert f"{path}: replayed 30 of 30 ticks (the whole mission), " in out
    assert out.rstrip().endswith("bit-exact")


def test_a_log_cut_short_is_replayed_as_far_as_it_goes_and_not_called_full(
    log: tuple[Path, Records], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, _ = log
    data = path.read_bytes()
    starts, start = [], 8
    with open(path, "rb") as f:  # cut inside the third chunk, as a crash would
        for rec in StreamReader(f, emit_chunks=True).records:
            if isinstance(rec, Chunk):
                starts.append(start)
            start = f.tell()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: starts[2] + 100])  # (a 4th chunk may hold only the closing records)
    result = replay(cut)
    assert result.exact and not result.complete and not result.full
    assert 10 <= result.ticks < 30 and result.planned_ticks == 30 and result.ran_ticks is None
    assert any("cut short at byte" in why for why in result.incomplete)
    assert any("no /summary record" in why for why in result.incomplete)
    assert f"the log holds {result.ticks} of the 30 ticks the mission was planned for (its config)" in (
        result.incomplete)
    assert main(["replay", str(cut)]) == 1
    out = capsys.readouterr().out
    assert f"INCOMPLETE: replayed {result.ticks} of 30 ticks" in out and "bit-exact" not in out


def test_a_finished_log_without_its_summary_is_not_a_full_replay(
    log: tuple[Path, Records], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, records = log
    p = _rewrite(records, tmp_path / "nosummary.mcap", lambda topic, t, rec: topic != "/summary")
    result = replay(p)
    assert result.ticks == 30 and result.exact and not result.full
    assert result.incomplete == ["the log holds no /summary record (the mission's log was never closed)"]
    assert main(["replay", str(p)]) == 1
    assert "not a full replay" in capsys.readouterr().out


def test_a_missing_tick_is_named(log: tuple[Path, Records], tmp_path: Path) -> None:
    _, records = log
    p = _rewrite(records, tmp_path / "gap.mcap",
                 lambda topic, t, rec: not (topic in ("/measurement", "/tick") and rec.get("k") == 12))
    result = replay(p)
    assert not result.full
    assert "1 ticks have no /measurement record (the first: tick 12)" in result.incomplete
    assert "the log holds 29 of the 30 ticks the mission ran (its summary)" in result.incomplete


def test_a_tick_without_its_closing_record_is_named(log: tuple[Path, Records], tmp_path: Path) -> None:
    _, records = log
    p = _rewrite(records, tmp_path / "open.mcap",
                 lambda topic, t, rec: not (topic == "/tick" and rec["k"] == 29))
    result = replay(p)
    assert not result.full and any("(the first: tick 29)" in why for why in result.incomplete)


def test_a_mission_that_stopped_early_replays_fully_and_says_it_stopped(
    log: tuple[Path, Records], tmp_path: Path
) -> None:
    """The log of an aborted mission is whole: all it ran is replayed; the shortfall is the mission's."""
    _, records = log

    def short_summary(topic: str, rec: dict[str, Any]) -> dict[str, Any]:
        if topic != "/summary":
            return rec
        return {**rec, "completed": False, "outcome": "aborted", "loop": {**rec["loop"], "ticks": 15}}

    p = _rewrite(records, tmp_path / "stopped.mcap",
                 lambda topic, t, rec: topic in ("/config", "/summary") or t < 0.15 - 1e-9, short_summary)
    result = replay(p)
    assert (result.ticks, result.ran_ticks, result.planned_ticks) == (15, 15, 30) and result.full
    lines = describe(p, result)
    assert "replayed 15 of 15 ticks" in lines[0]
    assert lines[1:] == ["  note: the mission itself stopped after 15 of its 30 planned ticks",
                         "  note: the mission's summary says outcome aborted"]


def test_a_changed_decision_is_a_mismatch(
    log: tuple[Path, Records], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, records = log

    def nudge(topic: str, rec: dict[str, Any]) -> dict[str, Any]:
        if topic == "/estimate" and rec["k"] == 20 and rec["robot"] == 3:
            return {**rec, "zeta": rec["zeta"] + 1e-15}
        return rec

    p = _rewrite(records, tmp_path / "nudged.mcap", lambda *_: True, nudge)
    assert main(["replay", str(p)]) == 1
    out = capsys.readouterr().out
    assert "replayed 30 of 30 ticks" in out and "1 mismatches" in out and "tick 20 robot 3 zeta" in out


@pytest.mark.parametrize(
    ("topic", "change", "message"),
    [
        ("/measurement", lambda rec: {"m": rec["m"]}, r"the /measurement record at log time 0\.000 s"),
        ("/estimate", lambda rec: {**rec, "k": "x"}, r"the /estimate record at log time 0\.000 s"),
        ("/measurement", lambda rec: {**rec, "m": {"1": "garbage"}}, "tick 0's /measurement record"),
        ("/estimate", lambda rec: {**rec, "robot": 9}, "an /estimate for robot 9, not in the config"),
    ],
)
def test_records_that_are_not_what_daftc_writes_are_a_clear_error(
    log: tuple[Path, Records], tmp_path: Path, capsys: pytest.CaptureFixture[str],
    topic: str, change: Callable[[dict[str, Any]], dict[str, Any]], message: str,
) -> None:
    _, records = log
    first = next(i for i, (tp, _, _) in enumerate(records) if tp == topic)
    p = _rewrite(records, tmp_path / "odd.mcap", lambda *_: True,
                 lambda tp, rec: change(rec) if rec is records[first][2] else rec)
    with pytest.raises(ReplayError, match=message):
        replay(p)
    assert main(["replay", str(p)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"daftc replay: error: {p}: ") and len(err.splitlines()) == 1
