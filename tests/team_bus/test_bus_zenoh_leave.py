"""A peer bus that closes says goodbye; one that goes without it (its process crashed) is counted
lost, with the time on this bus's clock; a hostile goodbye is counted, never raised (the Zenoh
backend, host.team.bus_zenoh).  Three sessions over TCP on localhost; no sleeps: every wait is on
a condition with a timeout.  Skipped only when eclipse-zenoh is not installed."""

from __future__ import annotations

import contextlib
import importlib.util
import os
import socket

import pytest

from host.team.bus_registry import TeamBusConfig, make_bus

pytestmark = pytest.mark.skipif(importlib.util.find_spec("zenoh") is None,
                                reason="eclipse-zenoh is not installed (pip install '.[zenoh]')")
IDS = [1, 2, 3, 4]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_a_closed_peer_is_not_lost_a_crashed_one_is_and_a_bad_goodbye_is_counted() -> None:
    from host.team.bus_zenoh import ZenohBus

    prefix = f"daftc_test/{os.getpid()}/leave"
    port = _free_port()

    def bus(listen: str, connect: tuple[str, ...], t: float) -> ZenohBus:
        b = make_bus(TeamBusConfig(backend="zenoh", listen=(listen,), connect=connect, key_prefix=prefix,
                                   deliver_timeout_s=10.0), IDS, clock=lambda: t)
        assert isinstance(b, ZenohBus)
        return b

    a = bus(f"tcp/127.0.0.1:{port}", (), 4.5)
    b = bus("tcp/127.0.0.1:0", (f"tcp/127.0.0.1:{port}",), 1.0)
    c = bus("tcp/127.0.0.1:0", (f"tcp/127.0.0.1:{port}",), 2.0)
    try:
        assert a.wait_peers(2, 10.0), "the sessions never met"
        # a hostile goodbye: counted, nothing else changes
        c._session.put(f"{prefix}/bye/{c.origin:016x}", b"not a goodbye")
        with a._cond:
            assert a._cond.wait_for(lambda: a.bad_byes == 1, 10.0)
        assert a.peers_lost == 0 and len(a._peers) == 2
        # b closes: its goodbye comes before its token goes, so it is not lost
        b.close()
        with a._cond:
            assert a._cond.wait_for(lambda: len(a._peers) == 1, 10.0)
        assert a.peers_lost == 0 and a.peers_left_at == []
        # c "crashes": its session goes without a goodbye
        c._session.close()
        with a._cond:
            assert a._cond.wait_for(lambda: not a._peers, 10.0)
        assert a.peers_lost == 1 and a.peers_left_at == [4.5]  # when, on a's clock
        assert a.stats()["peers_lost"] == 1 and a.stats()["bad_byes"] == 1
    finally:
        a.close()
        b.close()
        with contextlib.suppress(Exception):  # its session is gone already
            c.close()
