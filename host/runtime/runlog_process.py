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

Pipe framing (little-endian), parent to child::

    b"A" u32 len, JSON object      the metadata record (first frame, exactly once)
    b"B" u32 len, pickle           a batch: a list of (topic, log time ns, record) tuples

(pickle is safe here: both ends are this program, over an anonymous pipe.)

The child answers on its stdout with one line: ``ready`` or ``error <message>``.
"""

from __future__ import annotations

import contextlib
import json
import os
import pickle
import select
import signal
import struct
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import IO, Any

from host.runtime.runlog import RunLogError, RunLogWriter, encode_record

ROOT = Path(__file__).resolve().parents[2]
_F_SETPIPE_SZ = 1031
_AUTO_SYNC_RECORDS = 4096
_FRAME = struct.Struct("<cI")


class RunLogProcess:
    """Same interface as :class:`RunLogWriter` (``write``, ``sync``, ``close``), written by a child."""

    def __init__(
        self,
        path: str | Path,
        flush_every_s: float = 1.0,
        metadata: dict[str, str] | None = None,
        ready_timeout_s: float = 60.0,
    ) -> None:
        self.path = Path(path).resolve()
        self.records = 0
        self.closed = False
        self._batch: list[tuple[str, int, dict[str, Any]]] = []
        self._buf = bytearray()
        # the child's stderr: a file, so that it can never fill up and stall the child
        self._errors = tempfile.TemporaryFile()  # noqa: SIM115 (closed in close())
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "host.runtime.runlog_process", str(self.path), repr(flush_every_s)],
            cwd=ROOT,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self._errors,
            start_new_session=True,  # Ctrl-C at the terminal stops the mission, not its log
        )
        assert self._proc.stdin is not None and self._proc.stdout is not None
        self._fd = self._proc.stdin.fileno()
        with contextlib.suppress(OSError):  # a larger pipe rides out a slow disk
            import fcntl

            fcntl.fcntl(self._fd, _F_SETPIPE_SZ, 1 << 20)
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

    def close(self) -> None:
        """Send what is queued, let the writer finish the file, and check that it did."""
        if self.closed:
            return
        self.closed = True
        try:
            self.sync()
        finally:
            assert self._proc.stdin is not None
            with contextlib.suppress(OSError):
                self._proc.stdin.close()
            try:
                code = self._proc.wait(timeout=120)
            except subprocess.TimeoutExpired:
                self._kill()
                code = -1
        try:
            if code != 0:
                raise RunLogError(f"{self.path}: the log writer failed (exit {code}): {self._stderr()}")
        finally:
            self._errors.close()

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


def _read_exact(stream: IO[bytes], n: int) -> bytes | None:
    """``n`` bytes, or None at end-of-file (a frame cut short by a dying parent is dropped)."""
    data = stream.read(n)
    return data if data is not None and len(data) == n else None


def serve(path: str, flush_every_s: float, stdin: IO[bytes], stdout: IO[str]) -> int:
    """The child: read frames from ``stdin`` until end-of-file, write them with a RunLogWriter."""
    head = _read_exact(stdin, _FRAME.size)
    if head is None or head[:1] != b"A":
        stdout.write("error no metadata frame\n")
        stdout.flush()
        return 2
    meta_bytes = _read_exact(stdin, _FRAME.unpack(head)[1])
    metadata = json.loads(meta_bytes) if meta_bytes else {}
    try:
        writer = RunLogWriter(path, flush_every_s, metadata=metadata or None)
    except RunLogError as exc:
        stdout.write(f"error {exc}\n")
        stdout.flush()
        return 1
    stdout.write("ready\n")
    stdout.flush()
    try:
        while (head := _read_exact(stdin, _FRAME.size)) is not None:
            kind, n = _FRAME.unpack(head)
            if kind != b"B":
                raise RunLogError(f"{path}: the log writer got an unknown frame {kind!r}")
            data = _read_exact(stdin, n)
            if data is None:
                break
            for topic, ns, record in pickle.loads(data):
                writer.write_encoded(topic, ns, encode_record(record))
    finally:
        writer.close()
    return 0


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        sys.stderr.write("usage: python -m host.runtime.runlog_process PATH FLUSH_EVERY_S\n")
        return 2
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # stop at end-of-file only, never half-way
    return serve(args[0], float(args[1]), sys.stdin.buffer, sys.stdout)


if __name__ == "__main__":
    sys.exit(main())
