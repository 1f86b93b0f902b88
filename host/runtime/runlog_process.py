"""The run log written by a separate process, so that building, compressing and writing MCAP
chunks never runs inside a control tick.

    log = RunLogProcess("out/log.mcap", flush_every_s=1.0, metadata={...})
    log.write("/tick", t, {"k": k})       # encodes the record (JSON) and queues it
    log.sync()                            # once per tick: the queued records go down the pipe
    log.close()                           # the writer finishes the file and exits

The tick only queues its records and, once per tick, pickles the batch and hands it to a
pipe in one ``write``.  A child process (``python -m host.runtime.runlog_process PATH
FLUSH_S``) encodes them as JSON and runs a ``RunLogWriter`` on them: same records, same
bytes, same chunking by log time.  Measured in a 20 s in-process demo, writing in the tick
cost 0.33 ms per tick plus 2.7 ms (median) for each 1 s chunk flush, and a flush inside a
real-time tick made it overrun; JSON-encoding alone in the tick cost 0.19 ms per tick.

Crashes: when the parent dies, however it dies, the child reads end-of-file and finishes the
file properly, so only records not yet synced (at most one tick) are lost; the child ignores
Ctrl-C (it is in its own session) and stops only at end-of-file.  A child that cannot create
the file reports it before the constructor returns; one that dies later makes the next
``sync`` raise :class:`~host.runtime.runlog.RunLogError`.

The child drains the pipe in bursts and never waits inside ``read`` (its end is non-blocking):
it takes what the pipe holds, and finding it empty sleeps ``_IDLE_S`` (20 ms) before looking
again.  So the parent's once-per-tick ``write`` lands in the pipe (1 MiB) without waking the
child: a reader blocked in ``read`` is woken by every write, and on a busy machine the woken
child takes the parent's CPU, so that the parent's ``write`` lasted as long as the child's work
and a wait for the CPU (9.3 s of a 101 s demo at load 5).  Data in the pipe is as safe as data
read: the child reads it to the end whatever happens to the parent.

Figures (``figures=True``, what ``daftc demo`` and ``daftc run --out`` use): the child also feeds
every record, as :class:`~host.runtime.runlog.RunLogReader` would yield it (decoded back from the
JSON it wrote, log time ns / 1e9), to a :class:`host.plots_data.FigureData` (only the numbers the
figures draw are kept; turned into arrays every ``_COMPACT_EVERY_RECORDS`` records by
``FigureData.compact``, so that little is left to convert once the mission ends) and imports
:mod:`host.plots` meanwhile.  If the parent asks for figures
(:meth:`RunLogProcess.request_figures`) before ``close``, the child,
once the file is finished, says ``closed`` (``close`` returns then) and draws the figures of
:func:`host.plots.plot_log` from that data, in host.plots' parallel worker processes, while the parent writes
its summary; :meth:`RunLogProcess.figures` waits for them.  The PNGs are the ones
``daftc plot LOG`` draws from the finished file, without reading it back.

Started ahead (:class:`WriterAhead`, what the mission does): the child is started before the
handshake, as ``python -m host.runtime.runlog_process --ahead [--figures]``, so that its interpreter
start and imports (and in figures mode matplotlib's) overlap the mission's own setup instead of
being waited for (0.44 s at load 7); it creates nothing until a ``P`` frame names its file, and
exits having written nothing when its pipe closes first (:meth:`WriterAhead.discard`, or the
parent dying).  :class:`RunLogProcess` ``(..., ahead=WriterAhead(...))`` then works as if it had
started it.

Pipe framing (little-endian), parent to child::

    b"P" u32 len, JSON object      {"path": ..., "flush_every_s": ...} (started ahead only; first)

    b"A" u32 len, JSON object      the metadata record (first frame, exactly once)
    b"B" u32 len, pickle           a batch: a list of (topic, log time ns, record) tuples
    b"F" u32 len, JSON object      draw the figures: {"out": DIR} (figures mode; last frame)

(pickle is safe here: both ends are this program, over an anonymous pipe.)

The child answers on its stdout with one line: ``ready`` or ``error <message>``; in figures
mode, once the file is finished, ``closed``, then after drawing ``figures <JSON>`` (the PNGs
written, the figures not drawn and why, or the error that stopped the drawing).
"""

from __future__ import annotations

import contextlib
import gc
import json
import os
import pickle
import select
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from host.errors import HostError
from host.runtime.runlog import RunLogError, RunLogWriter, complete_log_end, encode_record

ROOT = Path(__file__).resolve().parents[2]
_F_SETPIPE_SZ = 1031
_AUTO_SYNC_RECORDS = 4096
_FRAME = struct.Struct("<cI")
_READ_SIZE = 1 << 20  # the child reads up to the whole pipe at once
_IDLE_S = 0.02  # the child finds the pipe empty: it looks again this much later (writes gather)


class FiguresError(HostError):
    """The run log's writer could not draw the figures (nothing to plot, an output directory that
    cannot be created, a writer that died while drawing)."""


@dataclass
class FiguresDone:
    """What the log writer drew (as :class:`host.plots.PlotResult`: the PNGs in figure order,
    the figures not drawn and why)."""

    written: list[Path] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)


def _spawn(args: list[str], errors: IO[bytes]) -> subprocess.Popen[bytes]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "host.runtime.runlog_process", *args],
        cwd=ROOT,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=errors,
        start_new_session=True,  # Ctrl-C at the terminal stops the mission, not its log
    )
    assert proc.stdin is not None
    with contextlib.suppress(OSError):  # a larger pipe rides out a slow disk
        import fcntl

        fcntl.fcntl(proc.stdin.fileno(), _F_SETPIPE_SZ, 1 << 20)
    return proc


class WriterAhead:
    """A log writer's process started before its file is known: it starts Python and imports what
    it needs (in figures mode matplotlib too) while the caller does its own setup; it creates
    nothing until :class:`RunLogProcess` (``ahead=``) names the file.  :meth:`discard` (or the
    caller exiting) closes its pipe: it then exits having written nothing."""

    def __init__(self, figures: bool = False) -> None:
        self.figures = figures
        # the child's stderr: a file, so that it can never fill up and stall the child
        self.errors = tempfile.TemporaryFile()  # noqa: SIM115 (closed by its RunLogProcess or discard)
        self.proc = _spawn(["--ahead", *(["--figures"] if figures else [])], self.errors)
        self.taken = False

    def discard(self) -> None:
        """Not needed after all (no log): the child, which has written nothing, is stopped."""
        if self.taken:
            return
        self.taken = True
        assert self.proc.stdin is not None
        with contextlib.suppress(OSError):
            self.proc.stdin.close()
        try:
            self.proc.kill()  # it may still be importing: no need to wait for it to read end-of-file
            self.proc.wait()
        finally:
            if self.proc.stdout is not None:
                self.proc.stdout.close()
            self.errors.close()


class RunLogProcess:
    """Same interface as :class:`RunLogWriter` (``write``, ``sync``, ``close``), written by a child
    (started here, or ahead of time: ``ahead``, used if it is unused, alive and of the same
    ``figures`` mode, else discarded)."""

    def __init__(
        self,
        path: str | Path,
        flush_every_s: float = 1.0,
        metadata: dict[str, str] | None = None,
        ready_timeout_s: float = 60.0,
        figures: bool = False,
        ahead: WriterAhead | None = None,
    ) -> None:
        self.path = Path(path).resolve()
        self._path_as_given = str(path)  # how errors about the figures name the log
        self._figures_dir: Path | None = None
        self.records = 0
        self.closed = False
        self.figures_mode = figures
        self._figures_requested = False
        self._figures_done: FiguresDone | None = None
        self._batch: list[tuple[str, int, dict[str, Any]]] = []
        self._buf = bytearray()
        if ahead is not None and (ahead.taken or ahead.figures != figures or ahead.proc.poll() is not None):
            ahead.discard()  # not the writer wanted (or gone): start one as always
            ahead = None
        if ahead is not None:
            ahead.taken = True
            self._errors, self._proc = ahead.errors, ahead.proc
            where = json.dumps({"path": str(self.path), "flush_every_s": flush_every_s}).encode()
            self._buf += _FRAME.pack(b"P", len(where)) + where
        else:
            # the child's stderr: a file, so that it can never fill up and stall the child
            self._errors = tempfile.TemporaryFile()  # noqa: SIM115 (closed in close())
            self._proc = _spawn([str(self.path), repr(flush_every_s), *(["--figures"] if figures else [])],
                                self._errors)
        assert self._proc.stdin is not None and self._proc.stdout is not None
        self._fd = self._proc.stdin.fileno()
        meta = json.dumps(metadata or {}).encode()
        self._buf += _FRAME.pack(b"A", len(meta)) + meta
        self.sync()
        ready, _, _ = select.select([self._proc.stdout], [], [], ready_timeout_s)
        line = self._proc.stdout.readline().decode(errors="replace").strip() if ready else ""
        if line != "ready":
            self._kill()
            self._errors.close()
            detail = line.removeprefix("error ") if line else f"no answer within {ready_timeout_s:g} s"
            raise RunLogError(f"{self.path}: the log writer did not start: {detail}")

    def write(self, topic: str, t: float, record: dict[str, Any]) -> None:
        """Queue ``record`` on ``topic`` at log time ``t`` seconds (sent at the next ``sync``).

        The record must not be changed afterwards until ``sync`` (the mission builds a new
        dict for every record)."""
        self._batch.append((topic, round(t * 1e9), record))
        self.records += 1
        if len(self._batch) >= _AUTO_SYNC_RECORDS:
            self.sync()

    def sync(self) -> None:
        """Send the queued records to the writer (one ``write`` unless the pipe is full)."""
        if self._batch:
            data = pickle.dumps(self._batch, protocol=pickle.HIGHEST_PROTOCOL)
            self._buf += _FRAME.pack(b"B", len(data)) + data
            self._batch.clear()
        view = memoryview(self._buf)
        try:
            while view:
                view = view[os.write(self._fd, view) :]
        except OSError as exc:
            raise RunLogError(f"{self.path}: the log writer stopped: {exc}; {self._stderr()}") from exc
        finally:
            view.release()
        self._buf.clear()

    def request_figures(self, out_dir: str | Path) -> None:
        """Ask the writer to draw the figures into ``out_dir`` once the file is finished (figures
        mode only; call before :meth:`close`, collect them with :meth:`figures`)."""
        if not self.figures_mode or self.closed:
            raise RunLogError(f"{self.path}: figures can only be requested before close, in figures mode")
        if not self._figures_requested:
            self._figures_requested = True
            self._figures_dir = Path(out_dir)
            req = json.dumps({"out": str(Path(out_dir).resolve()), "log": self._path_as_given}).encode()
            self._buf += _FRAME.pack(b"F", len(req)) + req

    def close(self) -> None:
        """Send what is queued, let the writer finish the file, and check that it did.

        With figures requested, returns once the file is finished; the writer draws on."""
        if self.closed:
            return
        self.closed = True
        drawing = False
        try:
            self.sync()
        finally:
            assert self._proc.stdin is not None
            with contextlib.suppress(OSError):
                self._proc.stdin.close()
            # the file is finished when the child says so; then it draws on (figures())
            drawing = self._figures_requested and self._answer(120.0) == "closed"
            if not drawing:
                self._figures_requested = False
                try:
                    code = self._proc.wait(timeout=120)
                except subprocess.TimeoutExpired:
                    self._kill()
                    code = -1
        if drawing:
            return
        try:
            if code != 0:
                raise RunLogError(f"{self.path}: the log writer failed (exit {code}): {self._stderr()}")
        finally:
            self._errors.close()

    def figures(self, timeout_s: float = 600.0) -> FiguresDone:
        """Wait for the figures asked for with :meth:`request_figures` (after :meth:`close`).

        Raises :class:`FiguresError` if nothing could be drawn (the message says why)."""
        if self._figures_done is not None:
            return self._figures_done
        if not (self.closed and self._figures_requested):
            raise RunLogError(f"{self.path}: no figures were requested, or the log is not closed")
        try:
            line = self._answer(timeout_s)
            try:
                code = self._proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                self._kill()
                code = -1
            if not line.startswith("figures "):
                raise FiguresError(f"{self.path}: the log writer stopped before drawing the figures "
                                   f"(exit {code}): {self._stderr()}")
            done = json.loads(line.removeprefix("figures "))
            if "error" in done:
                raise FiguresError(done["error"])
            out = self._figures_dir if self._figures_dir is not None else self.path.parent
            written = [out / Path(p).name for p in done["written"]]
            self._figures_done = FiguresDone(written, dict(done["failed"]))
            return self._figures_done
        finally:
            self._figures_requested = False
            self._errors.close()

    def _answer(self, timeout_s: float) -> str:
        """The child's next line on its stdout ("" at end-of-file or after ``timeout_s``)."""
        assert self._proc.stdout is not None
        ready, _, _ = select.select([self._proc.stdout], [], [], timeout_s)
        return self._proc.stdout.readline().decode(errors="replace").strip() if ready else ""

    def _stderr(self) -> str:
        """The last line the child wrote to its stderr (its exception, if it died of one)."""
        if self._proc.poll() is None:
            return "the writer is still running"
        self._errors.seek(0)
        text = self._errors.read().decode(errors="replace").strip()
        return text.splitlines()[-1] if text else "no message"

    def _kill(self) -> None:
        self._proc.kill()
        self._proc.wait()

    def __enter__(self) -> RunLogProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _Bursts:
    """The pipe's bytes, read in bursts: the child never waits in ``read`` (where each of the
    parent's writes would wake it); it takes what the pipe holds, and when it is empty sleeps
    ``idle_s`` before looking again, so the parent's writes gather in the pipe meanwhile."""

    def __init__(self, stream: IO[bytes], idle_s: float = _IDLE_S) -> None:
        self._fd: int | None = None
        try:
            fd = stream.fileno()
            os.set_blocking(fd, False)
            self._fd = fd
        except (AttributeError, OSError, ValueError):  # not a real file: read it as a stream
            pass
        self._read = getattr(stream, "read1", stream.read)
        self._idle_s = idle_s
        self._buf = bytearray()
        self._pos = 0
        self._eof = False

    def _chunk(self) -> bytes:
        """What the pipe holds now (b"" at end-of-file), after waiting for something to arrive."""
        if self._fd is None:
            return self._read(_READ_SIZE)
        while True:
            try:
                return os.read(self._fd, _READ_SIZE)
            except BlockingIOError:
                time.sleep(self._idle_s)

    def read(self, n: int) -> bytes | None:
        """``n`` bytes, or None at end-of-file (a frame cut short by a dying parent is dropped)."""
        while len(self._buf) - self._pos < n:
            if self._eof:
                return None
            if self._pos:
                del self._buf[: self._pos]
                self._pos = 0
            chunk = self._chunk()
            if not chunk:
                self._eof = True
                continue
            self._buf += chunk
        out = bytes(self._buf[self._pos : self._pos + n])
        self._pos += n
        return out


def _read_exact(stream: _Bursts, n: int) -> bytes | None:
    """``n`` bytes, or None at end-of-file (a frame cut short by a dying parent is dropped)."""
    return stream.read(n)


def serve_ahead(stdin: IO[bytes], stdout: IO[str], figures: bool = False) -> int:
    """The child started ahead: import what it needs, wait for the ``P`` frame naming its file,
    then :func:`serve`.  End-of-file first: exit 0, nothing written."""
    preload = _preload_plots() if figures else None  # the writer's own modules are imported already
    pipe = _Bursts(stdin)
    head = _read_exact(pipe, _FRAME.size)
    if head is None:
        return 0  # discarded: no log after all
    data = _read_exact(pipe, _FRAME.unpack(head)[1]) if head[:1] == b"P" else None
    if data is None:
        stdout.write("error no file named\n")
        stdout.flush()
        return 2
    where = json.loads(data)
    return serve(str(where["path"]), float(where["flush_every_s"]), stdin, stdout, figures,
                 pipe=pipe, preload=preload)


def serve(path: str, flush_every_s: float, stdin: IO[bytes], stdout: IO[str], figures: bool = False,
          *, pipe: _Bursts | None = None, preload: threading.Thread | None = None) -> int:
    """The child: read frames from ``stdin`` until end-of-file, write them with a RunLogWriter
    (and in figures mode keep the records and draw the figures when asked).  ``pipe``/``preload``:
    the stdin reader and the plots' import already started (:func:`serve_ahead`)."""
    pipe = pipe if pipe is not None else _Bursts(stdin)
    head = _read_exact(pipe, _FRAME.size)
    if head is None or head[:1] != b"A":
        stdout.write("error no metadata frame\n")
        stdout.flush()
        return 2
    meta_bytes = _read_exact(pipe, _FRAME.unpack(head)[1])
    metadata = json.loads(meta_bytes) if meta_bytes else {}
    try:
        writer = RunLogWriter(path, flush_every_s, metadata=metadata or None)
    except RunLogError as exc:
        stdout.write(f"error {exc}\n")
        stdout.flush()
        return 1
    stdout.write("ready\n")
    stdout.flush()
    # no cyclic garbage collection while the records come in: they are trees (no cycles), and the
    # figures' data grows all mission long, so every full collection walked all of it again (the
    # unpickling alone took 5x longer with the collector on); it is back on before the drawing
    gc.disable()
    kept: _Kept | None = _Kept() if figures else None
    if figures and preload is None:
        preload = _preload_plots()
    request: dict[str, Any] | None = None
    try:
        while (head := _read_exact(pipe, _FRAME.size)) is not None:
            kind, n = _FRAME.unpack(head)
            if kind not in (b"B", b"F") or (kind == b"F" and kept is None):
                raise RunLogError(f"{path}: the log writer got an unknown frame {kind!r}")
            data = _read_exact(pipe, n)
            if data is None:
                break
            if kind == b"F":
                request = json.loads(data)
                continue
            batch = pickle.loads(data)
            encoded = [encode_record(record) for _, _, record in batch]
            for (topic, ns, _), enc in zip(batch, encoded, strict=True):
                writer.write_encoded(topic, ns, enc)
            if kept is not None:
                kept.add(batch, encoded)
    finally:
        writer.close()
        gc.enable()
    if kept is None:
        return 0
    stdout.write("closed\n")
    stdout.flush()
    if request is not None:
        if preload is not None:
            preload.join()
        size = os.path.getsize(path)
        with open(path, "rb") as f:
            from mcap.reader import make_reader

            summary = make_reader(f).get_summary()
        chunks = summary.statistics.chunk_count if summary is not None and summary.statistics else 0
        name = str(request.get("log", path))
        done = draw_kept(name, kept, Path(request["out"]), complete_log_end(size, chunks))
        stdout.write("figures " + json.dumps(done) + "\n")
        stdout.flush()
    return 0


def _preload_plots() -> threading.Thread:
    """Import host.plots (matplotlib, scipy) in the background while the records come in."""

    def load() -> None:
        with contextlib.suppress(Exception):  # an import error shows again when the figures are drawn
            import host.plots  # noqa: F401

    thread = threading.Thread(target=load, name="preload-plots", daemon=True)
    thread.start()
    return thread


#: topics whose records the figures read only as numbers, None, strings and list positions
#: (host.plots_data.FigureData: float(), int(), indexing): for them the record as the mission built it
#: gives FigureData exactly what the JSON the log holds decodes to (floats round-trip through repr,
#: tuples and lists index alike, their keys are already strings), so they are not decoded back.
#: tests/runtime/test_runlog_figures.py checks both give the same figures' data.
#: the figures' data is compacted (FigureData.compact) every this many records: ~1 s of the demo's log
_COMPACT_EVERY_RECORDS = 2048
_AS_BUILT = frozenset({"/estimate", "/measurement", "/team", "/link_stats", "/consistency"})


class _Kept:
    """What the figures need, gathered while the records come in, fed to a FigureData exactly as
    RunLogReader would yield them: the records of :data:`_AS_BUILT` as they came (equivalent, see
    there), every other one decoded back from the JSON the log holds (``as_built=False``: every
    record decoded back, the plain reference)."""

    def __init__(self, as_built: bool = True) -> None:
        from host.plots_data import FigureData

        self.data = FigureData()
        self.error: Exception | None = None  # the first record that is not what daftc writes
        self.last_time_s: float | None = None
        self.as_built = _AS_BUILT if as_built else frozenset()
        self._since_compact = 0  # records added since the figures' data was last compacted

    def add(self, batch: list[tuple[str, int, dict[str, Any]]], encoded: list[bytes]) -> None:
        if not batch:
            return
        self._since_compact += len(batch)
        if self._since_compact >= _COMPACT_EVERY_RECORDS and self.error is None:
            # the lists gathered so far become arrays now, while the mission runs, not after it
            # (FigureData.finish, which the figures wait for, then has ~1 s of lists left)
            self._since_compact = 0
            self.data.compact()
        self.last_time_s = batch[-1][1] / 1e9
        if self.error is not None:
            return
        from host.plots_data import RecordError

        wants = self.data.wants  # the figures ignore most topics: decode only what they keep
        as_built = self.as_built
        keep = [(topic, ns, rec) for (topic, ns, rec) in batch if wants(topic)]
        decoded = iter(json.loads(b"[" + b",".join(e for (topic, _, _), e in zip(batch, encoded, strict=True)
                                                     if topic not in as_built and wants(topic)) + b"]"))
        add = self.data.add
        try:
            for topic, ns, rec in keep:
                add(topic, ns / 1e9, rec if topic in as_built else next(decoded))
        except RecordError as exc:
            self.error = exc


def draw_kept(path: str, kept: _Kept, out: Path, log_end: str) -> dict[str, Any]:
    """The figures of :func:`host.plots.plot_log` for a finished log from what the writer kept,
    drawn by host.plots' worker pool.  Returns ``{"written": [paths in figure order],
    "failed": {name: why}}`` or ``{"error": text}`` (the words plot_log's PlotError would say)."""
    from host.plots import FIGURES, PlotError, PlotResult, draw_figures

    if kept.error is not None:
        return {"error": f"{path}: {kept.error}"}
    data = kept.data.finish()
    if not data.robots:
        return {"error": f"{path}: nothing to plot, no figure written: the log holds no /estimate record "
                         f"of a measured robot; {log_end}"}
    result = PlotResult(complete=True, log_end=log_end, last_time_s=kept.last_time_s)
    workers = min(len(FIGURES), max(1, os.cpu_count() or 1))
    try:
        draw_figures(path, data, out, result, FIGURES, workers=workers)
    except PlotError as exc:
        return {"error": str(exc)}
    except Exception as exc:  # reported to the parent, which raises it as FiguresError
        return {"error": f"{path}: drawing the figures failed: {type(exc).__name__}: {exc}"}
    return {"written": [str(p) for p in result.written], "failed": dict(result.failed)}


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if args[:1] == ["--ahead"] and args[1:] in ([], ["--figures"]):
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        return serve_ahead(sys.stdin.buffer, sys.stdout, figures=args[1:] == ["--figures"])
    figures = args[2:] == ["--figures"]
    if len(args) != 2 and not figures:
        sys.stderr.write("usage: python -m host.runtime.runlog_process PATH FLUSH_EVERY_S [--figures]\n"
                         "       python -m host.runtime.runlog_process --ahead [--figures]\n")
        return 2
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # stop at end-of-file only, never half-way
    return serve(args[0], float(args[1]), sys.stdin.buffer, sys.stdout, figures)


if __name__ == "__main__":
    _code = main()
    # every answer is written and the file finished (or the error reported): leave without the
    # interpreter's teardown (freeing matplotlib, numpy and the figures' data took 0.9 s at load 8,
    # all of it waited for by the parent, after the figures were done)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(_code)
