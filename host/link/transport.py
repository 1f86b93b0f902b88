"""The abstract byte transport and the registry of backends chosen by URL.

A :class:`Transport` is a bidirectional byte pipe to a gateway.  Its public
methods are template methods: they check the state and count traffic, then call
the backend's ``_write_internal`` / ``_read_internal`` / ``_close_internal``
(the python-can ``send`` / ``_recv_internal`` pattern).

URLs (pyserial's ``serial_for_url`` style):

============================  ==================================================
``/dev/ttyUSB0``, ``COM3``    a serial device (also a pty slave like /dev/pts/5)
``socket://HOST:PORT``        TCP (e.g. ``daftc sim --port socket://...``)
``loop://``                   pyserial's loopback: what is written is read back
``virtual://NAME``            an in-process pipe: two transports opened on the
                              same NAME are the two ends (tests)
``sim://SCENARIO?seed=N``     the emulator in this process, in lockstep with the
                              mission's simulated clock (host/link/inprocess.py);
                              ``&clock=host``: its gateway ticks on the host's
                              COMMANDs, as ``daftc sim`` does over a stream
``hostile:K=V,...:URL``       a seeded damaging line (bit flips, lost, doubled
                              and garbage bytes and frames) in front of URL
                              (host/link/hostile.py)
============================  ==================================================
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from types import TracebackType
from typing import Any

from host.link.errors import TransportClosedError, TransportError


class Transport(abc.ABC):
    """A byte pipe.  ``read`` returns what is available (``b""`` after ``timeout`` seconds)."""

    def __init__(self, url: str) -> None:
        self.url = url
        self.closed = False
        self.bytes_written = 0
        self.bytes_read = 0

    def write(self, data: bytes) -> None:
        """Send all of ``data``; raises LinkLostError if the peer went away."""
        if self.closed:
            raise TransportClosedError(f"{self.url}: write after close")
        if data:
            self._write_internal(bytes(data))
            self.bytes_written += len(data)

    def read(self, timeout: float = 0.0) -> bytes:
        """Bytes received, waiting at most ``timeout`` seconds for the first one."""
        if self.closed:
            raise TransportClosedError(f"{self.url}: read after close")
        data = self._read_internal(max(0.0, timeout))
        self.bytes_read += len(data)
        return data

    def close(self) -> None:
        """Release the device; closing twice is harmless."""
        if not self.closed:
            self.closed = True
            self._close_internal()

    def reset_input(self) -> None:
        """Discard anything received but not read (after a reconnect, say)."""
        if not self.closed:
            self._reset_input_internal()

    def __enter__(self) -> Transport:
        return self

    def __exit__(
        self, t: type[BaseException] | None, v: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.url}{' closed' if self.closed else ''}>"

    @abc.abstractmethod
    def _write_internal(self, data: bytes) -> None: ...

    @abc.abstractmethod
    def _read_internal(self, timeout: float) -> bytes: ...

    @abc.abstractmethod
    def _close_internal(self) -> None: ...

    def _reset_input_internal(self) -> None:
        while self._read_internal(0.0):
            pass


Opener = Callable[..., Transport]


def _serial(url: str, **kwargs: Any) -> Transport:
    from host.link.serial_transport import SerialTransport

    return SerialTransport(url, **kwargs)


def _virtual(url: str, **kwargs: Any) -> Transport:
    from host.link.virtual import VirtualTransport

    return VirtualTransport(url, **kwargs)


def _inprocess(url: str, **kwargs: Any) -> Transport:
    from host.link.inprocess import open_sim

    return open_sim(url, **kwargs)


def _hostile(url: str, **kwargs: Any) -> Transport:
    from host.link.hostile import HostileTransport

    return HostileTransport(url, **kwargs)


#: URL scheme -> opener; a URL without a scheme is a serial device path
BACKENDS: dict[str, Opener] = {
    "serial": _serial,
    "socket": _serial,
    "loop": _serial,
    "virtual": _virtual,
    "sim": _inprocess,
    "hostile": _hostile,
}


def scheme_of(url: str) -> str:
    if url.lower().startswith("hostile:"):  # hostile:PARAMS:INNER_URL (no "//" after the scheme)
        return "hostile"
    head, sep, _ = url.partition("://")
    return head.lower() if sep else "serial"


def open_transport(url: str, **kwargs: Any) -> Transport:
    """Open the transport ``url`` names; keyword arguments go to the backend (e.g. ``baudrate``)."""
    if not url:
        raise TransportError("empty port URL: give a device such as /dev/ttyUSB0 or socket://HOST:PORT")
    scheme = scheme_of(url)
    opener = BACKENDS.get(scheme)
    if opener is None:
        known = ", ".join(f"{s}:" if s == "hostile" else f"{s}://" for s in BACKENDS if s != "serial")
        raise TransportError(f"{url}: unknown scheme {scheme!r}; use a device path or one of {known}")
    return opener(url, **kwargs)
