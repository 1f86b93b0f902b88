"""The run log: every tick's records in an MCAP file (what Foxglove and ROS 2 open).

Each record is a JSON object on a topic (``/tick``, ``/telemetry``, ``/estimate``,
``/command``, ``/link_stats``, ``/event``, ``/config``...), with the log time in
nanoseconds of run time.  JSON keeps floats exact (``repr`` round-trips), which
``daftc replay`` relies on for bit-exact comparison.

The writer flushes a chunk every ``flush_every_s`` of log time (default 1 s),
so a crash loses at most that much; :func:`read_log` reads a file that was
never finished (no summary section) up to its last complete chunk.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any, Protocol

from mcap.exceptions import McapError
from mcap.records import Channel, Metadata
from mcap.records import Message as McapMessage
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from host.errors import HostError

PROFILE = "daftc"
_SCHEMA = json.dumps({"type": "object"}).encode()


class RunLogError(HostError):
    """A run log cannot be written or read."""


class RunLog(Protocol):
    """What the mission writes to: :class:`RunLogWriter`, or the process-backed
    :class:`host.runtime.runlog_process.RunLogProcess` that real-time runs use."""

    def write(self, topic: str, t: float, record: dict[str, Any]) -> None: ...

    def sync(self) -> None: ...

    def close(self) -> None: ...


def encode_record(record: dict[str, Any]) -> bytes:
    """A record as the log stores it: compact JSON (floats round-trip exactly through ``repr``)."""
    return json.dumps(record, separators=(",", ":"), allow_nan=True).encode()


class RunLogWriter:
    """Append JSON records to an MCAP file, flushing every ``flush_every_s`` of log time."""

    def __init__(self, path: str | Path, flush_every_s: float = 1.0, metadata: dict[str, str] | None = None):
        self.path = Path(path)
        try:
            self._file: IO[bytes] = open(self.path, "wb")  # noqa: SIM115 (closed in close())
        except OSError as exc:
            raise RunLogError(f"{self.path}: cannot create the log: {exc}") from exc
        self._writer = Writer(self._file, compression=CompressionType.ZSTD, chunk_size=1 << 20)
        self._writer.start(profile=PROFILE, library="daftc")
        if metadata:
            self._writer.add_metadata("daftc", metadata)
        self._schema = self._writer.register_schema(name="daftc.record", encoding="jsonschema", data=_SCHEMA)
        self._channels: dict[str, int] = {}
        self._flush_every_ns = int(flush_every_s * 1e9)
        self._next_flush_ns = self._flush_every_ns
        self.records = 0
        self.closed = False

    def write(self, topic: str, t: float, record: dict[str, Any]) -> None:
        """Add ``record`` on ``topic`` at log time ``t`` seconds."""
        self.write_encoded(topic, round(t * 1e9), encode_record(record))

    def write_encoded(self, topic: str, ns: int, data: bytes) -> None:
        """Add an already encoded record (:func:`encode_record`) at log time ``ns`` nanoseconds."""
        channel = self._channels.get(topic)
        if channel is None:
            channel = self._writer.register_channel(
                topic=topic, message_encoding="json", schema_id=self._schema
            )
            self._channels[topic] = channel
        self._writer.add_message(channel_id=channel, log_time=ns, data=data, publish_time=ns)
        self.records += 1
        if ns >= self._next_flush_ns:
            self._writer.flush()
            self._next_flush_ns = ns + self._flush_every_ns

    def sync(self) -> None:
        """Nothing to do: records are in the writer as soon as ``write`` returns (the
        process-backed writer, :class:`host.runtime.runlog_process.RunLogProcess`, sends here)."""

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self._writer.finish()
            self._file.close()

    def __enter__(self) -> RunLogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _records(path: str | Path) -> Iterator[Any]:
    """MCAP records in file order, stopping quietly where an unfinished file ends."""
    try:
        f = open(path, "rb")  # noqa: SIM115 (closed below)
    except OSError as exc:
        raise RunLogError(f"{path}: cannot open the log: {exc}") from exc
    with f:
        try:
            yield from StreamReader(f, skip_magic=False, emit_chunks=False).records
        except (McapError, EOFError, ValueError, struct.error) as exc:
            if f.tell() <= 8:
                raise RunLogError(f"{path}: not an MCAP log: {exc}") from exc
            # an unfinished file (the run crashed): everything up to the last whole chunk is kept


def read_log(path: str | Path) -> Iterator[tuple[str, float, dict[str, Any]]]:
    """Yield ``(topic, t_seconds, record)`` in file order; a file whose run crashed is read up
    to its last complete chunk."""
    topics: dict[int, str] = {}
    for rec in _records(path):
        if isinstance(rec, Channel):
            topics[rec.id] = rec.topic
        elif isinstance(rec, McapMessage):
            yield topics[rec.channel_id], rec.log_time / 1e9, json.loads(rec.data)


def read_metadata(path: str | Path) -> dict[str, str]:
    """The run's metadata record (config hash, scenario, versions), or {}."""
    for rec in _records(path):
        if isinstance(rec, Metadata) and rec.name == "daftc":
            return dict(rec.metadata)
        if isinstance(rec, McapMessage):
            break
    return {}
