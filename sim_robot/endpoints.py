"""Where the host connects: an in-process object, a pty, or a TCP socket.

``InProcessEndpoint``  bytes in / bytes out with no OS device; pyserial-like (``write``,
                       ``read``, ``in_waiting``) plus ``advance(dt)`` to move simulated time.
                       Its clock is whatever the caller does: lockstep by ``advance`` (the
                       gateway's ``explicit`` policy) or by the host's frames (``host``).
``PtyEndpoint``        a pseudo-terminal; the host opens :attr:`PtyEndpoint.path` like
                       ``/dev/ttyUSB0`` (pyserial ``serial.Serial(path)``).  A client is
                       detected by the master's POLLHUP clearing (pyserial's ``open()``
                       flushes input, so a READY sent before the client opened is lost): the
                       server announces READY again on every new client.
``SocketEndpoint``     ``socket://HOST:PORT``: a TCP server (loopback by default) that takes
                       one client at a time (port 0 picks a free port; see :attr:`port`).

The pty and socket endpoints share one small interface used by :mod:`sim_robot.server`:
``fileno()`` (to poll), ``accept() -> bool`` (True when a new client just connected),
``connected``, ``receive() -> bytes`` (what the client sent; empty if nothing; a
disconnect sets ``connected`` False), ``send(data)`` (non-blocking; bytes that do not fit
wait in a bounded queue; a chunk that does not fit is dropped whole and counted in
``dropped``) and ``close()``.
"""

from __future__ import annotations

import errno
import os
import select
import socket
import termios
import tty
from dataclasses import dataclass
from typing import Protocol

from sim_robot.errors import EndpointError
from sim_robot.gateway import Gateway

MAX_PENDING = 1 << 20  # bytes queued for a slow client before dropping (whole chunks)


class StreamEndpoint(Protocol):
    connected: bool
    dropped: int

    def fileno(self) -> int: ...
    def accept(self) -> bool: ...
    def receive(self) -> bytes: ...
    def send(self, data: bytes) -> None: ...
    def flush(self) -> None: ...
    def describe(self) -> str: ...
    def close(self) -> None: ...


@dataclass(frozen=True)
class PortSpec:
    """A parsed ``--port``: kind ``pty`` or ``socket`` (with host and port)."""

    kind: str
    host: str = "127.0.0.1"
    port: int = 0


def parse_port(spec: str) -> PortSpec:
    """``pty`` or ``socket://HOST:PORT`` (HOST defaults to 127.0.0.1, PORT 0 = any free port)."""
    if spec == "pty":
        return PortSpec("pty")
    prefix = "socket://"
    if spec.startswith(prefix):
        rest = spec[len(prefix) :]
        host, sep, port_text = rest.rpartition(":")
        if not sep:
            raise EndpointError(f"--port {spec!r}: expected socket://HOST:PORT")
        try:
            port = int(port_text)
        except ValueError:
            raise EndpointError(f"--port {spec!r}: port {port_text!r} is not a number") from None
        if not 0 <= port <= 65535:
            raise EndpointError(f"--port {spec!r}: port must lie in 0..65535")
        return PortSpec("socket", host.strip("[]") or "127.0.0.1", port)
    raise EndpointError(f"--port {spec!r}: expected 'pty' or 'socket://HOST:PORT'")


class InProcessEndpoint:
    """The gateway as a file-like object in the host's own process (no OS device)."""

    def __init__(self, gateway: Gateway) -> None:
        self.gateway = gateway
        self.is_open = True

    def write(self, data: bytes | bytearray | memoryview) -> int:
        """Host -> gateway.  In the ``host`` policy this may run ticks."""
        if not self.is_open:
            raise EndpointError("write on a closed in-process endpoint")
        self.gateway.receive(data)
        return len(data)

    def read(self, size: int = -1) -> bytes:
        """Gateway -> host: up to ``size`` queued bytes (all when negative); never blocks."""
        if not self.is_open:
            raise EndpointError("read on a closed in-process endpoint")
        return self.gateway.read(size)

    @property
    def in_waiting(self) -> int:
        return self.gateway.pending_output

    def reset_input_buffer(self) -> None:
        self.gateway.read()

    def advance(self, dt: float) -> int:
        """Move simulated time on by dt seconds (lockstep); returns the ticks run."""
        return self.gateway.advance(dt)

    def advance_to(self, t: float) -> int:
        """Run every tick that completes by simulated time t (seconds since the start)."""
        return self.gateway.advance_to(round(t * 1e6))

    @property
    def time(self) -> float:
        """Simulated seconds since the start (the end of the last tick run)."""
        return self.gateway.now_us / 1e6

    def close(self) -> None:
        self.is_open = False


def open_in_process(scenario: str, seed: int | None = None, policy: str = "explicit") -> InProcessEndpoint:
    """An in-process endpoint running a scenario (a file or a shipped name, e.g. ``partial_fault``)."""
    from sim_robot.scenario import load_scenario

    return InProcessEndpoint(load_scenario(scenario).gateway(policy=policy, seed=seed))


class _Pending:
    """Bytes waiting for a slow client.  Chunks are whole frames: one that does not fit is
    dropped whole (counted), so the client never sees a torn frame."""

    def __init__(self) -> None:
        self.buf = bytearray()
        self.dropped = 0

    def add(self, data: bytes) -> None:
        if len(self.buf) + len(data) > MAX_PENDING:
            self.dropped += len(data)
            return
        self.buf += data


class PtyEndpoint:
    """A pseudo-terminal whose slave the host opens like a serial device."""

    def __init__(self) -> None:
        try:
            master, slave = os.openpty()
        except OSError as exc:
            raise EndpointError(f"cannot open a pty: {exc}") from exc
        try:
            tty.setraw(slave, termios.TCSANOW)
            self.path = os.ttyname(slave)
        finally:
            os.close(slave)  # only the client holds the slave, so its open/close shows as POLLHUP
        os.set_blocking(master, False)
        self._master = master
        self._pending = _Pending()
        self.connected = False

    @property
    def dropped(self) -> int:
        return self._pending.dropped

    def fileno(self) -> int:
        return self._master

    def describe(self) -> str:
        return self.path

    def _hup(self) -> bool:
        p = select.poll()
        p.register(self._master, select.POLLIN | select.POLLHUP)
        return any(ev & select.POLLHUP for _, ev in p.poll(0))

    def accept(self) -> bool:
        """True when a client has just opened the slave."""
        if self.connected:
            return False
        if self._hup():
            return False
        self.connected = True
        self._pending.buf.clear()
        return True

    def receive(self) -> bytes:
        if not self.connected:
            return b""
        chunks: list[bytes] = []
        while True:
            try:
                data = os.read(self._master, 4096)
            except BlockingIOError:
                break
            except OSError as exc:
                if exc.errno == errno.EIO:  # every slave fd closed
                    self.connected = False
                    break
                raise EndpointError(f"pty read failed: {exc}") from exc
            if not data:
                break
            chunks.append(data)
        if self.connected and not chunks and self._hup():
            self.connected = False
        return b"".join(chunks)

    def send(self, data: bytes) -> None:
        if not self.connected:
            return  # nobody on the line: the bytes go nowhere, as on a real UART
        self._pending.add(data)
        self.flush()

    def flush(self) -> None:
        buf = self._pending.buf
        while buf and self.connected:
            try:
                n = os.write(self._master, buf)
            except BlockingIOError:
                return
            except OSError as exc:
                if exc.errno == errno.EIO:
                    self.connected = False
                    return
                raise EndpointError(f"pty write failed: {exc}") from exc
            del buf[:n]

    def close(self) -> None:
        if self._master >= 0:
            os.close(self._master)
            self._master = -1
        self.connected = False


class SocketEndpoint:
    """A TCP server for one client at a time (``socket://HOST:PORT``)."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0) -> None:
        try:
            self._server = socket.create_server((host, port))
        except OSError as exc:
            raise EndpointError(f"cannot listen on {host}:{port}: {exc}") from exc
        self._server.setblocking(False)
        self.host = host
        self.port = int(self._server.getsockname()[1])
        self._client: socket.socket | None = None
        self._pending = _Pending()
        self.connected = False

    @property
    def dropped(self) -> int:
        return self._pending.dropped

    def fileno(self) -> int:
        return self._client.fileno() if self._client is not None else self._server.fileno()

    def describe(self) -> str:
        return f"socket://{self.host}:{self.port}"

    def accept(self) -> bool:
        if self._client is not None:
            return False
        try:
            client, _ = self._server.accept()
        except BlockingIOError:
            return False
        client.setblocking(False)
        client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._client = client
        self._pending.buf.clear()
        self.connected = True
        return True

    def _drop_client(self) -> None:
        if self._client is not None:
            self._client.close()
        self._client = None
        self.connected = False

    def receive(self) -> bytes:
        if self._client is None:
            return b""
        chunks: list[bytes] = []
        while True:
            try:
                data = self._client.recv(4096)
            except BlockingIOError:
                break
            except OSError:
                self._drop_client()
                break
            if not data:  # orderly close
                self._drop_client()
                break
            chunks.append(data)
        return b"".join(chunks)

    def send(self, data: bytes) -> None:
        if self._client is None:
            return
        self._pending.add(data)
        self.flush()

    def flush(self) -> None:
        buf = self._pending.buf
        while buf and self._client is not None:
            try:
                n = self._client.send(buf)
            except BlockingIOError:
                return
            except OSError:
                self._drop_client()
                return
            del buf[:n]

    def close(self) -> None:
        self._drop_client()
        self._server.close()


def open_stream_endpoint(spec: PortSpec) -> PtyEndpoint | SocketEndpoint:
    if spec.kind == "pty":
        return PtyEndpoint()
    return SocketEndpoint(spec.host, spec.port)
