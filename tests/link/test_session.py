"""The gateway handshake against a scripted gateway on a virtual transport, in simulated time."""

from __future__ import annotations

import itertools
from collections.abc import Callable

import pytest

import protocol
from host.link import open_transport
from host.link.errors import HandshakeError, IncompatibleGatewayError, NoGatewayError
from host.link.session import GatewaySession
from host.runtime.clock import SimClock

_names = itertools.count()


class FakeGateway:
    """Answers like a gateway would, each time simulated time advances."""

    def __init__(self, url: str, ready: protocol.Ready | None, version: int = protocol.PROTOCOL_VERSION,
                 refuse: int | None = None) -> None:
        self.end = open_transport(url)
        self.decoder = protocol.FrameDecoder()
        self.ready = ready
        self.version = version
        self.refuse = refuse
        self.received: list[protocol.Message] = []

    def step(self, _t: float) -> None:
        for msg in self.decoder.feed(self.end.read(0.0)):
            self.received.append(msg)
            if isinstance(msg, protocol.Hello) and self.ready is not None:
                self.end.write(protocol.encode_frame(self.ready, version=self.version))
            elif isinstance(msg, (protocol.Config, protocol.RobotAddress)):
                refused = self.refuse == msg.MSG_ID
                code = protocol.ErrorCode.OUT_OF_RANGE if refused else protocol.ErrorCode.OK
                self.end.write(protocol.encode_frame(protocol.Error(code=code, ref_id=msg.MSG_ID, ref_seq=0,
                                                                    detail=0)))


def _ready(**over: int) -> protocol.Ready:
    kw = {"protocol_version": protocol.PROTOCOL_VERSION, "schema_hash": protocol.SCHEMA_HASH, "build_id": 7,
          "role": protocol.Role.GATEWAY, "capabilities": protocol.Capabilities.RADIO, "max_robots": 12}
    kw.update(over)
    return protocol.Ready(**kw)


def _setup(**gw: object) -> tuple[GatewaySession, FakeGateway, SimClock, Callable[[], None]]:
    url = f"virtual://session-{next(_names)}"
    host_end = open_transport(url)
    fake = FakeGateway(url, **gw)  # type: ignore[arg-type]
    clock = SimClock()
    clock.advance_hooks.append(fake.step)
    session = GatewaySession(host_end, clock, robots=[1, 2, 3, 4])

    def close() -> None:
        host_end.close()
        fake.end.close()

    return session, fake, clock, close


def test_handshake_configures_the_gateway() -> None:
    session, fake, clock, close = _setup(ready=_ready())
    ready = session.handshake(timeout_s=2.0)
    assert ready.build_id == 7
    configs = [m for m in fake.received if isinstance(m, protocol.Config)]
    assert len(configs) == 1 and configs[0].robot_mask == 0b11110
    assert clock.now() < 0.1  # simulated time: a handful of 10 ms waits
    close()


def test_no_gateway_is_a_clear_error_after_the_timeout() -> None:
    session, fake, clock, close = _setup(ready=None)
    with pytest.raises(NoGatewayError, match="no READY from a gateway within 1 s"):
        session.handshake(timeout_s=1.0)
    assert clock.now() == pytest.approx(1.0, abs=0.02)
    assert sum(isinstance(m, protocol.Hello) for m in fake.received) == 4  # retried every 0.25 s
    close()


def test_other_protocol_version_names_both_sides() -> None:
    session, _, _, close = _setup(ready=_ready(protocol_version=9, schema_hash=0xABCDEF01), version=9)
    with pytest.raises(IncompatibleGatewayError) as info:
        session.handshake(timeout_s=1.0)
    text = str(info.value)
    assert "gateway speaks protocol v9 (schema 0xABCDEF01)" in text
    assert f"this host speaks v{protocol.PROTOCOL_VERSION} (schema 0x{protocol.SCHEMA_HASH:08X})" in text
    close()


def test_same_version_other_schema_is_refused() -> None:
    session, _, _, close = _setup(ready=_ready(schema_hash=0x12345678))
    with pytest.raises(IncompatibleGatewayError, match="schema 0x12345678"):
        session.handshake(timeout_s=1.0)
    close()


def test_a_refused_config_is_reported() -> None:
    session, _, _, close = _setup(ready=_ready(), refuse=protocol.Config.MSG_ID)
    with pytest.raises(HandshakeError, match="refused CONFIG: out_of_range"):
        session.handshake(timeout_s=1.0)
    close()


def test_a_gateway_reset_is_detected_and_reconfigured() -> None:
    session, fake, clock, close = _setup(ready=_ready())
    session.handshake(timeout_s=1.0)
    # a reboot: line noise, then the boot delimiter and READY, as the firmware sends them
    fake.end.write(b"\x13\x37" + b"\x00" + protocol.encode_frame(_ready(build_id=8)))
    assert session.poll() == []
    assert session.gateway_resets == 1 and session.ready is not None and session.ready.build_id == 8
    clock.spend(0.01)
    assert sum(isinstance(m, protocol.Config) for m in fake.received) == 2
    assert session.decoder.errors == 1  # the noise was counted
    close()
