"""Damaged run logs, property-style: a real small log with bits flipped and bytes cut off at many
positions.  Only the documented errors come out (RunLogError and its subclasses), a damaged
finished log never reads as good data, and a cut-short log reads as an exact prefix of the
whole one, losing no complete chunk."""

from __future__ import annotations

import random
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from runlog_samples import mission_log

from host.cli import main
from host.runtime.runlog import (
    MAGIC,
    RunLogCorruptError,
    RunLogError,
    RunLogReader,
    RunLogTruncatedError,
    read_log,
)

Records = list[tuple[str, float, dict]]


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> tuple[bytes, Records, list[tuple[int, int, str]]]:
    """The log's bytes, its records, and its layout: (start, end, kind) of every top-level record."""
    path = mission_log(tmp_path_factory.mktemp("log") / "log.mcap", duration_s=0.3, flush_every_s=0.1)
    data = path.read_bytes()
    records = list(read_log(path))
    layout = []
    with open(path, "rb") as f:
        start = len(MAGIC)
        for rec in StreamReader(f, emit_chunks=True).records:
            layout.append((start, f.tell(), type(rec).__name__))
            start = f.tell()
    return data, records, layout


def _write(tmp_path: Path, data: bytes, name: str = "damaged.mcap") -> Path:
    p = tmp_path / name
    p.write_bytes(data)
    return p


def _flipped(data: bytes, pos: int, bit: int) -> bytes:
    b = bytearray(data)
    b[pos] ^= 1 << bit
    return bytes(b)


def _assert_damage_is_reported(path: Path, size: int) -> RunLogError:
    """Reading raises a documented error that names the file and, if damage, the byte."""
    with pytest.raises(RunLogError) as info:
        list(read_log(path))
    exc = info.value
    assert str(exc).startswith(f"{path}: ")
    if isinstance(exc, RunLogCorruptError):
        assert f"damaged at byte {exc.offset}:" in str(exc) and 0 <= exc.offset <= size
    return exc


def test_the_sample_log_is_a_real_multi_chunk_log(log: tuple[bytes, Records, list]) -> None:
    _, records, layout = log
    kinds = [k for _, _, k in layout]
    assert kinds[0] == "Header" and kinds[-1] == "Footer" and "DataEnd" in kinds
    # 3 of 0.1 s, and one more when records follow the one that cut the last (the exit E-STOP event)
    assert kinds.count("Chunk") >= 3 and "Metadata" in kinds and "MessageIndex" in kinds
    assert sum(1 for topic, _, _ in records if topic == "/tick") == 30


def test_a_bit_flipped_in_any_record_of_a_finished_log_is_reported(
    log: tuple[bytes, Records, list], tmp_path: Path
) -> None:
    """Every top-level record (and both magics): a flip in its head and one in its body."""
    data, _, layout = log
    rng = random.Random(12)
    positions = [0, 5, len(data) - 1, len(data) - 8]  # the opening and the closing magic
    for start, end, _ in layout:
        positions.append(rng.randrange(start, start + 9))  # opcode and length
        if end > start + 9:
            positions.append(rng.randrange(start + 9, end))  # the record's fields
    seen: set[str] = set()
    for pos in positions:
        p = _write(tmp_path, _flipped(data, pos, rng.randrange(8)))
        exc = _assert_damage_is_reported(p, len(data))
        seen.add(type(exc).__name__)
    assert seen == {"RunLogError", "RunLogCorruptError"}  # magic/profile, and damage


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(where=st.floats(0, 1, exclude_max=True), bit=st.integers(0, 7))
def test_a_bit_flipped_anywhere_in_a_finished_log_is_reported(
    log: tuple[bytes, Records, list], tmp_path: Path, where: float, bit: int
) -> None:
    data, _, _ = log
    p = _write(tmp_path, _flipped(data, int(where * len(data)), bit))
    _assert_damage_is_reported(p, len(data))


def _chunk_ends_and_counts(path: Path) -> list[tuple[int, int]]:
    """(end offset, messages) of each chunk of the undamaged log."""
    out = []
    with open(path, "rb") as f:
        for rec in StreamReader(f, emit_chunks=True).records:
            if isinstance(rec, Chunk):
                out.append((f.tell(), sum(isinstance(r, Message) for r in breakup_chunk(rec))))
    return out


def _check_cut(
    tmp_path: Path, data: bytes, records: Records, chunks: list[tuple[int, int]], n: int, strict: bool = True
) -> None:
    p = _write(tmp_path, data[:n], "cut.mcap")
    if n == 0:
        with pytest.raises(RunLogError, match="an empty file"):
            list(read_log(p))
        return
    reader = RunLogReader(p)
    got = list(reader)  # a cut-short file is no error for the reader ...
    assert not reader.finished and reader.cut is not None and reader.cut.offset <= n
    assert f"cut short at byte {reader.cut.offset} of {n}" in reader.describe_end()
    want = sum(count for end, count in chunks if end <= n)
    assert got == records[:want]  # ... it yields exactly the complete chunks' records, unchanged
    if not strict:
        return
    with pytest.raises(RunLogTruncatedError) as info:  # ... but read_log says so after them
        list(read_log(p))
    assert info.value.offset == reader.cut.offset and info.value.size == n


def test_a_log_cut_at_any_record_boundary_reads_as_its_complete_prefix(
    log: tuple[bytes, Records, list], tmp_path: Path
) -> None:
    data, records, layout = log
    path = _write(tmp_path, data, "whole.mcap")
    chunks = _chunk_ends_and_counts(path)
    cuts = {0, 1, 7, 8, 9, len(data) - 1, len(data) - 8}
    for start, end, _ in layout:
        cuts |= {start, (start + end) // 2}  # at the record, and inside it
    for n in sorted(c for c in cuts if c < len(data)):
        _check_cut(tmp_path, data, records, chunks, n, strict=n % 7 == 0)


@settings(max_examples=30, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(where=st.floats(0, 1, exclude_max=True))
def test_a_log_cut_at_any_byte_reads_as_its_complete_prefix(
    log: tuple[bytes, Records, list], tmp_path: Path, where: float
) -> None:
    data, records, _ = log
    chunks = _chunk_ends_and_counts(_write(tmp_path, data, "whole.mcap"))
    _check_cut(tmp_path, data, records, chunks, int(where * len(data)))


@settings(max_examples=25, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(where=st.floats(0, 1, exclude_max=True), cut=st.floats(0, 1, exclude_max=True),
       bit=st.integers(0, 7))
def test_a_flip_in_a_cut_short_log_is_reported_or_changes_nothing_read(
    log: tuple[bytes, Records, list], tmp_path: Path, where: float, cut: float, bit: int
) -> None:
    """An unfinished log has no data-section CRC: a flip in it is caught by a chunk's CRC or the
    structure checks, or it lies where nothing read depends on it (the metadata values)."""
    data, records, _ = log
    n = max(1, int(cut * len(data)))
    p = _write(tmp_path, _flipped(data[:n], int(where * n), bit))
    reader = RunLogReader(p)
    try:
        got = list(reader)
    except RunLogError as exc:
        assert str(exc).startswith(f"{p}: ")
        return
    assert got == records[: len(got)]  # what it reads is the log's own, unchanged
    assert not reader.finished and reader.cut is not None  # and it says the log is cut short


def test_garbage_empty_and_foreign_files_are_clear_errors(tmp_path: Path) -> None:
    cases = {
        "empty.mcap": (b"", "an empty file"),
        "garbage.mcap": (random.Random(3).randbytes(4000), "not an MCAP log"),
        "text.mcap": (b"# a README, not a log\n" * 10, "not an MCAP log"),
        "png.mcap": (b"\x89PNG\r\n\x1a\n" + bytes(100), "not an MCAP log"),
    }
    for name, (data, message) in cases.items():
        with pytest.raises(RunLogError, match=message):
            list(read_log(_write(tmp_path, data, name)))


def test_an_mcap_file_that_is_not_a_daftc_log_is_a_clear_error(tmp_path: Path) -> None:
    from mcap.writer import Writer

    p = tmp_path / "other.mcap"
    with open(p, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="other")
        w.finish()
    with pytest.raises(RunLogError, match="not a daftc run log: its MCAP profile is 'ros2'"):
        list(read_log(p))


def test_a_header_only_log_is_cut_short_with_nothing_in_it(
    log: tuple[bytes, Records, list], tmp_path: Path
) -> None:
    data, _, layout = log
    header_end = layout[0][1]
    reader = RunLogReader(_write(tmp_path, data[:header_end]))
    assert list(reader) == [] and reader.cut is not None and reader.cut.offset == header_end


@pytest.mark.parametrize("damage", ["flip_chunk", "flip_metadata", "flip_summary", "garbage", "empty",
                                    "header_only", "cut"])
def test_the_commands_report_damage_in_one_line_and_write_nothing(
    log: tuple[bytes, Records, list], tmp_path: Path, capsys: pytest.CaptureFixture[str], damage: str
) -> None:
    data, _, layout = log
    chunk = next(s for s, _, k in layout if k == "Chunk")
    meta = next(s for s, _, k in layout if k == "Metadata")
    summary = next(e for _, e, k in layout if k == "DataEnd")
    damaged = {
        "flip_chunk": _flipped(data, chunk + 200, 3),
        "flip_metadata": _flipped(data, meta + 40, 0),
        "flip_summary": _flipped(data, summary + 20, 6),
        "garbage": b"\x00" * 512,
        "empty": b"",
        "header_only": data[: layout[0][1]],
        "cut": data[: len(data) // 2],
    }[damage]
    p = _write(tmp_path, damaged)
    out = tmp_path / "figures"
    codes = (main(["replay", str(p)]), main(["plot", str(p), "--out", str(out)]))
    err = capsys.readouterr().err
    if damage == "cut":  # a crash's log: replayed and drawn as far as it goes, and said so
        assert codes == (1, 1)
        assert "cut short at byte" in err  # the plot's warning
        assert sorted(f.name for f in out.iterdir()) == sorted(
            f"{n}.png" for n in ("trajectories", "probabilities", "theta_zeta", "wheel_speeds",
                                 "formation_link", "consistency", "separation"))
        return
    assert codes == (2, 2)
    lines = err.splitlines()
    assert len(lines) == 2 and lines[0].startswith(f"daftc replay: error: {p}: ")
    assert lines[1].startswith(f"daftc plot: error: {p}: ")
    assert "Traceback" not in err
    assert not out.exists()  # nothing written, not even the directory


def _silent_zstd_flip(chunk: bytes) -> int:
    """A byte of a zstd frame whose flip still decompresses, to different data (zstd frames as
    the mcap writer makes them carry no checksum of their own)."""
    import zstandard

    original = zstandard.decompress(chunk)
    for pos in range(len(chunk) // 2, len(chunk)):
        try:
            if zstandard.decompress(_flipped(chunk, pos, 0)) != original:
                return pos
        except zstandard.ZstdError:
            continue
    raise AssertionError("no silently decompressing flip found")


@pytest.mark.parametrize("finished", [True, False])
def test_a_flip_that_decompresses_cleanly_is_caught_by_the_chunk_crc(
    log: tuple[bytes, Records, list], tmp_path: Path, finished: bool
) -> None:
    data, _, layout = log
    start, end, _ = next(r for r in layout if r[2] == "Chunk")
    with open(_write(tmp_path, data, "whole.mcap"), "rb") as f:
        chunk = next(r for r in StreamReader(f, emit_chunks=True).records if isinstance(r, Chunk))
    at = data.index(chunk.data, start)  # where the compressed bytes sit in the file
    damaged = _flipped(data, at + _silent_zstd_flip(chunk.data), 0)
    p = _write(tmp_path, damaged if finished else damaged[: end + 10])  # unfinished: no data CRC
    with pytest.raises(RunLogCorruptError, match=rf"damaged at byte {start}: chunk 1 \(log time "
                       r"0\.000-0\.\d+ s\): its CRC does not match"):
        list(RunLogReader(p))


@pytest.mark.parametrize("finished", [True, False])
def test_a_flip_in_a_message_index_is_named_even_without_the_data_crc(
    log: tuple[bytes, Records, list], tmp_path: Path, finished: bool
) -> None:
    """A message index repeats what its chunk holds, so it is checked against it: a flip in one is
    found there, also in a log cut short (which has no data-section CRC)."""
    data, _, layout = log
    start, end, _ = [r for r in layout if r[2] == "MessageIndex"][1]
    damaged = _flipped(data, end - 3, 2)  # the last entry's offset into the chunk
    chunk_2 = [s for s, _, k in layout if k == "Chunk"][1]
    p = _write(tmp_path, damaged if finished else damaged[:chunk_2])
    with pytest.raises(RunLogCorruptError) as info:
        list(read_log(p))
    assert info.value.offset == start and info.value.topic is not None
    assert "the message index of channel" in str(info.value)
    assert f"({info.value.topic}) after chunk 1 does not match that chunk's records" in str(info.value)
