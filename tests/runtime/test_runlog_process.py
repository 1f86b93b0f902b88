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


Records = list[tuple[str, float, dict[str, object]]]


# -- figures drawn by the writer from the records it holds (daftc demo, daftc run --out) ----------
def _replay_into(log: RunLogProcess, records: Records) -> None:
    last = None
    for topic, t, rec in records:
        if last is not None and t != last:
            log.sync()
        log.write(topic, t, rec)  # type: ignore[arg-type]
        last = t
    log.sync()


@pytest.fixture(scope="module")
def sample(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Records]:
    from runlog_samples import mission_log

    path = mission_log(tmp_path_factory.mktemp("fig") / "log.mcap", duration_s=0.3, flush_every_s=0.1)
    return path, list(read_log(path))


def test_the_writer_draws_the_same_figures_as_plot_log_without_reading_the_file_back(
    sample: tuple[Path, Records], tmp_path: Path
) -> None:
    from host.plots import FIGURES, plot_log

    _, records = sample
    log = RunLogProcess(tmp_path / "b.mcap", 0.1, figures=True)
    _replay_into(log, records)
    log.request_figures(tmp_path / "drawn")
    log.close()
    assert _finished(tmp_path / "b.mcap")  # close returned once the file was finished
    done = log.figures()
    assert done.failed == {}
    assert [p.stem for p in done.written] == list(FIGURES)
    assert list(read_log(tmp_path / "b.mcap")) == records
    expected = plot_log(tmp_path / "b.mcap", tmp_path / "read_back")
    assert expected.ok
    for ours, theirs in zip(done.written, expected.written, strict=True):
        assert ours == tmp_path / "drawn" / theirs.name
        assert ours.read_bytes() == theirs.read_bytes()  # pixel for pixel what daftc plot draws
    assert log.figures() is done  # asking again waits for nothing


def test_a_log_with_nothing_to_plot_fails_as_plot_log_does(
    sample: tuple[Path, Records], tmp_path: Path
) -> None:
    from host.plots import PlotError, plot_log
    from host.runtime.runlog_process import FiguresError

    _, records = sample
    path = tmp_path / "config_only.mcap"
    log = RunLogProcess(path, 0.1, figures=True)
    _replay_into(log, [r for r in records if r[0] == "/config"])
    log.request_figures(tmp_path / "figs")
    log.close()
    with pytest.raises(FiguresError) as ours:
        log.figures()
    with pytest.raises(PlotError) as theirs:
        plot_log(path, tmp_path / "figs2")
    assert str(ours.value) == str(theirs.value)  # the same words, the log's end described alike
    assert "nothing to plot" in str(ours.value)
    assert not (tmp_path / "figs").exists()


def test_figures_mode_without_a_request_draws_nothing_and_closes_as_before(tmp_path: Path) -> None:
    log = RunLogProcess(tmp_path / "x.mcap", 0.5, figures=True)
    _fill(log, 20)
    log.close()
    assert _finished(tmp_path / "x.mcap") and log._proc.returncode == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.mcap"]
    with pytest.raises(RunLogError, match="no figures were requested"):
        log.figures()


def test_figures_can_only_be_asked_of_a_figures_mode_writer_before_close(tmp_path: Path) -> None:
    plain = RunLogProcess(tmp_path / "p.mcap")
    with pytest.raises(RunLogError, match="figures can only be requested"):
        plain.request_figures(tmp_path)
    plain.close()
    fig = RunLogProcess(tmp_path / "f.mcap", figures=True)
    fig.close()
    with pytest.raises(RunLogError, match="figures can only be requested"):
        fig.request_figures(tmp_path)


def test_a_writer_that_dies_while_drawing_is_reported(tmp_path: Path) -> None:
    from host.runtime.runlog_process import FiguresError

    log = RunLogProcess(tmp_path / "d.mcap", figures=True)
    _fill(log, 5)
    log.request_figures(tmp_path / "figs")
    log.close()
    log._proc.kill()
    with pytest.raises(FiguresError, match="stopped before drawing the figures"):
        log.figures()


def test_the_burst_reader_joins_frames_split_across_reads_and_drops_a_cut_one() -> None:
    import io

    from host.runtime.runlog_process import _Bursts

    class Trickle(io.RawIOBase):
        def __init__(self, data: bytes) -> None:
            self.data = data

        def read1(self, n: int) -> bytes:  # 3 bytes at most per read, as a slow pipe may give
            out, self.data = self.data[:3], self.data[3:]
            return out

    r = _Bursts(Trickle(b"abcdefghij"), idle_s=0.0)  # type: ignore[arg-type]
    assert r.read(4) == b"abcd" and r.read(5) == b"efghi"
    assert r.read(2) is None  # one byte left, then end-of-file: a cut frame is dropped


def test_the_burst_reader_waits_for_a_pipe_without_blocking_in_read() -> None:
    import os
    import threading

    from host.runtime.runlog_process import _Bursts

    r_fd, w_fd = os.pipe()
    with os.fdopen(r_fd, "rb") as rd:
        reader = _Bursts(rd, idle_s=0.001)
        assert not os.get_blocking(r_fd)  # the child's end never blocks: writes do not wake it
        writer = threading.Timer(0.05, lambda: (os.write(w_fd, b"late frame"), os.close(w_fd)))
        writer.start()
        assert reader.read(4) == b"late"  # found after some empty looks
        assert reader.read(6) == b" frame"
        assert reader.read(1) is None  # end-of-file
        writer.join()



def test_the_child_leaves_without_teardown_but_keeps_its_exit_status(tmp_path: Path) -> None:
    """The writer ends with os._exit (no interpreter teardown for the parent to wait for): its exit
    status still says what happened (0 a finished file, 2 a bad start), and its answers are all out."""
    import subprocess
    import sys

    from host.runtime.runlog_process import ROOT

    def child(*args: str, stdin: bytes = b"") -> subprocess.CompletedProcess[bytes]:
        return subprocess.run([sys.executable, "-m", "host.runtime.runlog_process", *args], cwd=ROOT,
                              input=stdin, capture_output=True, timeout=120, check=False)

    usage = child("only-one-argument")
    assert usage.returncode == 2 and b"usage:" in usage.stderr
    no_meta = child(str(tmp_path / "x.mcap"), "1.0")  # end-of-file before the metadata frame
    assert no_meta.returncode == 2 and no_meta.stdout == b"error no metadata frame\n"
    with RunLogProcess(tmp_path / "ok.mcap", 0.5) as log:
        _fill(log, 20)
    assert log._proc.returncode == 0 and _finished(tmp_path / "ok.mcap")


def test_a_writer_started_ahead_writes_the_same_file_and_nothing_before_it_is_named(tmp_path: Path) -> None:
    from host.runtime.runlog_process import WriterAhead

    meta = {"scenario": "partial_fault"}
    with RunLogProcess(tmp_path / "a.mcap", 0.5, metadata=meta) as a:
        _fill(a, 120)
    ahead = WriterAhead()
    assert ahead.proc.poll() is None and not list(tmp_path.glob("b*"))  # running, nothing written
    with RunLogProcess(tmp_path / "b.mcap", 0.5, metadata=meta, ahead=ahead) as b:
        assert b._proc is ahead.proc and ahead.taken
        _fill(b, 120)
    assert b._proc.returncode == 0
    assert (tmp_path / "b.mcap").read_bytes() == (tmp_path / "a.mcap").read_bytes()
    ahead.discard()  # taken: nothing happens
    assert b._proc.returncode == 0


def test_a_writer_ahead_that_does_not_fit_is_stopped_and_one_started_as_always(tmp_path: Path) -> None:
    from host.runtime.runlog_process import WriterAhead

    figures = WriterAhead(figures=True)
    with RunLogProcess(tmp_path / "a.mcap", 0.5, ahead=figures) as a:  # figures mode not asked
        assert a._proc is not figures.proc and not a.figures_mode
        _fill(a, 10)
    assert figures.proc.returncode is not None and _finished(tmp_path / "a.mcap")
    dead = WriterAhead()
    dead.proc.kill()
    dead.proc.wait()
    with RunLogProcess(tmp_path / "b.mcap", 0.5, ahead=dead) as b:
        assert b._proc is not dead.proc
        _fill(b, 10)
    assert _finished(tmp_path / "b.mcap")
    used = WriterAhead()
    with RunLogProcess(tmp_path / "c.mcap", 0.5, ahead=used):
        pass
    with RunLogProcess(tmp_path / "d.mcap", 0.5, ahead=used) as d:  # already taken: its own child
        assert d._proc is not used.proc
    assert _finished(tmp_path / "c.mcap") and _finished(tmp_path / "d.mcap")


def test_a_discarded_writer_ahead_exits_having_written_nothing(tmp_path: Path) -> None:
    import subprocess
    import sys

    from host.runtime.runlog_process import ROOT, WriterAhead

    ahead = WriterAhead(figures=True)
    ahead.discard()
    assert ahead.proc.returncode is not None and ahead.taken
    # end-of-file before the frame that names the file: exit 0, nothing written, nothing said
    done = subprocess.run([sys.executable, "-m", "host.runtime.runlog_process", "--ahead"], cwd=ROOT,
                          input=b"", capture_output=True, timeout=120, check=False)
    assert done.returncode == 0 and done.stdout == b""
    # anything else first: refused
    bad = subprocess.run([sys.executable, "-m", "host.runtime.runlog_process", "--ahead"], cwd=ROOT,
                         input=b"A\x02\x00\x00\x00{}", capture_output=True, timeout=120, check=False)
    assert bad.returncode == 2 and bad.stdout == b"error no file named\n"
    assert not list(tmp_path.iterdir())
