"""The serve loop: a gateway behind a pty or socket endpoint, on one of two clocks.

``realtime``  the gateway's ``explicit`` policy, advanced to the monotonic wall clock
              (one tick every tick_us of wall time); input is polled until the next tick.
lockstep      the gateway's ``host`` policy: time moves only when the host's frames
              complete a tick (see :mod:`sim_robot.gateway`), as fast as the CPU allows;
              for a given seed and byte stream the output is identical run after run.

Every new client gets a fresh READY (the bytes queued while nobody listened are dropped,
as on a UART with nothing attached).
"""

from __future__ import annotations

import select
import time
from collections.abc import Callable

from sim_robot.endpoints import PtyEndpoint, StreamEndpoint
from sim_robot.gateway import Gateway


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
) -> None:
    """Serve until ``stop()`` is true or simulated time reaches ``until_s``."""
    start = clock()
    next_status = start
    while not stop():
        if endpoint.accept():
            gateway.read()  # nobody heard it
            gateway.announce()
        if realtime:
            gateway.advance_to(int((clock() - start) * 1e6))
        if endpoint.connected:
            data = endpoint.receive()
            if data:
                gateway.receive(data)
            out = gateway.read()
            if out:
                endpoint.send(out)
            endpoint.flush()
        else:
            gateway.read()
        if until_s is not None and gateway.now_us >= until_s * 1e6:
            break
        now = clock()
        if on_status is not None and now >= next_status:
            on_status(gateway.status_line())
            next_status = now + status_interval
        timeout = poll_interval
        if realtime:
            due = start + (gateway.now_us + gateway.settings.tick_us) / 1e6
            timeout = max(0.0, min(timeout, due - now))
        if isinstance(endpoint, PtyEndpoint) and not endpoint.connected:
            select.select([], [], [], timeout)  # a pty with no client polls as HUP: just wait
        else:
            select.select([endpoint.fileno()], [], [], timeout)
