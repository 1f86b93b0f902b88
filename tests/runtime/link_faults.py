"""A ``sim://`` transport whose line fails on a schedule of mission time (for the link-loss tests).

``cut://SCENARIO`` opens the in-process emulator; every later open of the same URL reaches the same
emulated gateway (as reopening a USB port reaches the same Arduino, which resets: READY again).
From ``Cut.start`` to ``Cut.end`` (seconds of the simulated clock, ``None``: for ever) the line
fails: ``silent`` drops every byte both ways (the gateway keeps running, the robots get nothing);
``closed`` makes every read, write and open fail as a vanished device does.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from host.link.errors import LinkLostError, TransportError
from host.link.inprocess import InProcessTransport


@dataclass
class Cut:
    start: float = 5.0
    end: float | None = None
    mode: str = "silent"  # silent | closed
    shared: InProcessTransport | None = None
    now: float = 0.0  # the emulator's time
    offset: float = 0.0  # emulator time - the mission clock's (a second mission's clock starts at 0)
    opens: int = 0

    def new_session(self) -> None:
        """The next mission's clock starts at 0 where the emulator's time is ``now``."""
        self.offset = self.now

    def active(self) -> bool:
        return self.start <= self.now and (self.end is None or self.now < self.end)


CUT = Cut()


class CutTransport(InProcessTransport):
    def __new__(cls, url: str, **kw: Any) -> Any:
        return object.__new__(cls)

    def __init__(self, url: str, **kw: Any) -> None:
        CUT.opens += 1
        if CUT.shared is None:
            super().__init__(url.replace("cut://", "sim://"))
            CUT.shared = self
            return
        if CUT.active() and CUT.mode == "closed":
            raise TransportError(f"{url}: [Errno 2] No such file or directory")
        base = CUT.shared
        self.__dict__.update({k: v for k, v in base.__dict__.items() if k != "closed"})
        self.url = url
        self.closed = False
        base.gateway.announce()  # the reopened port resets the gateway: READY again

    def advance_to(self, t: float) -> None:
        CUT.now = t + CUT.offset
        super().advance_to(CUT.now)

    def _write_internal(self, data: bytes) -> None:
        if CUT.active():
            if CUT.mode == "closed":
                raise LinkLostError(f"{self.url}: write failed: [Errno 5] Input/output error")
            return
        super()._write_internal(data)

    def _read_internal(self, timeout: float) -> bytes:
        data = super()._read_internal(timeout)
        if CUT.active():
            if CUT.mode == "closed":
                raise LinkLostError(f"{self.url}: read failed: [Errno 5] Input/output error")
            return b""
        return data

    def _close_internal(self) -> None:
        pass


def install(monkeypatch: Any, start: float = 5.0, end: float | None = None, mode: str = "silent") -> Cut:
    """Register ``cut://`` for this test and reset the schedule."""
    from host.link.transport import BACKENDS

    CUT.__init__(start, end, mode)  # type: ignore[misc]
    monkeypatch.setitem(BACKENDS, "cut", CutTransport)
    return CUT
