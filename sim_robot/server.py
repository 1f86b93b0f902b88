"""The serve loop: a gateway behind a pty or socket endpoint, on one of two clocks.

``realtime``  the gateway's ``explicit`` policy, advanced to the monotonic wall clock
              (one tick every tick_us of wall time); input is polled until the next tick.
lockstep      the gateway's ``host`` policy: time moves only when the host's frames
              complete a tick (see :mod:`sim_robot.gateway`), as fast as the CPU allows;
              for a given seed and byte stream the output is identical run after run.

Every new client gets a fresh READY (the bytes queued while nobody listened are dropped,
as on a UART with nothing attached).  :class:`Server` does one round per :meth:`Server.step`
so tests can drive it in their own thread; :func:`serve` loops it.
"""

from __future__ import annotations

import select
import time
from collections.abc import Callable

from sim_robot.endpoints import PtyEndpoint, StreamEndpoint
from sim_robot.gateway import Gateway


class Server:
    """One gateway served on one stream endpoint."""

    def __init__(
        self,
        gateway: Gateway,
        endpoint: StreamEndpoint,
        *,
        realtime: bool,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.gateway = gateway
        self.endpoint = endpoint
        self.realtime = realtime
        self.clock = clock
        self.start = clock()
        self.clients = 0

    def step(self) -> None:
        """Accept a client, advance the real-time clock, move bytes both ways (never blocks)."""
        gw, ep = self.gateway, self.endpoint
        if ep.accept():
            self.clients += 1
            gw.read()  # nobody heard it
            gw.announce()
        if self.realtime:
            gw.advance_to(int((self.clock() - self.start) * 1e6))
        if ep.connected:
            data = ep.receive()
            if data:
                gw.receive(data)
            out = gw.read()
            if out:
                ep.send(out)
            ep.flush()
        else:
            gw.read()

    def wait(self, timeout: float) -> None:
        """Block until input may be ready, the next real-time tick is due, or timeout passes."""
        if self.realtime:
            due = self.start + (self.gateway.now_us + self.gateway.settings.tick_us) / 1e6
            timeout = max(0.0, min(timeout, due - self.clock()))
        ep = self.endpoint
        if isinstance(ep, PtyEndpoint) and not ep.connected:
            select.select([], [], [], timeout)  # a pty with no client polls as HUP: just wait
        else:
            select.select([ep.fileno()], [], [], timeout)


def serve(
    gateway: Gateway,
    endpoint: StreamEndpoint,
    *,
    realtime: bool,
    stop: Callable[[], bool] = lambda: False,
    until_s: float | None = None,
    on_status: Callable[[str], None] | None = None,
    status_interval: float = 0.5,
    poll_interval: float = 0.05,
    clock: Callable[[], float] = time.monotonic,
) -> Server:
    """Serve until ``stop()`` is true or simulated time reaches ``until_s``; returns the server."""
    server = Server(gateway, endpoint, realtime=realtime, clock=clock)
    next_status = server.start
    while not stop():
        server.step()
        if until_s is not None and gateway.now_us >= until_s * 1e6:
            break
        now = clock()
        if on_status is not None and now >= next_status:
            on_status(gateway.status_line())
            next_status = now + status_interval
        server.wait(poll_interval)
    return server
