"""In-process byte pipes: ``virtual://NAME``.  The first two transports opened on a NAME are
its two ends; bytes written on one are read on the other.  No OS device, no threads needed
when both ends live in one thread (the emulator's in-process endpoint uses this)."""

from __future__ import annotations

import threading
from collections import deque

from host.link.errors import LinkLostError, TransportError
from host.link.transport import Transport


class _Channel:
    def __init__(self) -> None:
        self.queues: tuple[deque[bytes], deque[bytes]] = (deque(), deque())
        self.ends = 0
        self.closed = [False, False]
        self.cond = threading.Condition()


_CHANNELS: dict[str, _Channel] = {}
_LOCK = threading.Lock()


class VirtualTransport(Transport):
    def __init__(self, url: str, **_: object) -> None:  # serial options (baudrate) do not apply
        super().__init__(url)
        name = url.partition("://")[2]
        if not name:
            raise TransportError(f"{url}: virtual:// needs a channel name, e.g. virtual://gateway")
        with _LOCK:
            channel = _CHANNELS.setdefault(name, _Channel())
            if channel.ends >= 2:
                raise TransportError(f"{url}: both ends of this virtual channel are already open")
            self._side = channel.ends
            channel.ends += 1
        self._name = name
        self._channel = channel

    def _write_internal(self, data: bytes) -> None:
        ch = self._channel
        with ch.cond:
            if ch.closed[1 - self._side]:
                raise LinkLostError(f"{self.url}: the other end is closed")
            ch.queues[1 - self._side].append(data)
            ch.cond.notify_all()

    def _read_internal(self, timeout: float) -> bytes:
        ch = self._channel
        q = ch.queues[self._side]
        with ch.cond:
            if not q and timeout > 0 and not ch.closed[1 - self._side]:
                ch.cond.wait_for(lambda: bool(q) or ch.closed[1 - self._side], timeout)
            if q:
                data = b"".join(q)
                q.clear()
                return data
            if ch.closed[1 - self._side]:
                raise LinkLostError(f"{self.url}: the other end is closed")
            return b""

    def _close_internal(self) -> None:
        ch = self._channel
        with ch.cond:
            ch.closed[self._side] = True
            ch.cond.notify_all()
            if all(ch.closed) or ch.ends < 2:
                with _LOCK:
                    if _CHANNELS.get(self._name) is ch:
                        del _CHANNELS[self._name]
