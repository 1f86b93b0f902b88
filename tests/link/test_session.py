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
                 refuse: int | None = None, before_ready: tuple[protocol.Message, ...] = ()) -> None:
        self.before_ready = before_ready  # written in answer to HELLO, before the READY
        self.end = open_transport(url)
        self.decoder = protocol.FrameDecoder()
        self.ready = ready
        self.version = version
        self.refuse = refuse
        self.received: list[protocol.Message] = []

    def step(self, _t: float) -> None:
        for msg in self.decoder.feed(self.end.read(0.0)):
            self.received.append(msg)
            if isinstance(msg, protocol.Hello):
                self.end.write(b"".join(protocol.encode_frame(m) for m in self.before_ready))
                if self.ready is not None:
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
    # retried with backoff: at 0, 0.25 and 0.75 s (the next is due at 1.75 s)
    assert sum(isinstance(m, protocol.Hello) for m in fake.received) == 3
    assert session.counters["hellos_sent"] == 3 and session.counters["hello_retries"] == 2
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


def test_a_schema_refusal_before_the_ready_names_the_gateways_whole_hash() -> None:
    """README, Handshake 2: ERROR(schema_mismatch, detail = the low 16 bits) and a READY, either order."""
    refusal = protocol.Error(code=protocol.ErrorCode.SCHEMA_MISMATCH, ref_id=0x01, ref_seq=0, detail=0x5678)
    session, _, _, close = _setup(ready=_ready(schema_hash=0x12345678), before_ready=(refusal,))
    with pytest.raises(IncompatibleGatewayError, match="schema 0x12345678"):
        session.handshake(timeout_s=1.0)
    close()


def test_a_schema_refusal_without_ready_is_a_clear_error() -> None:
    refusal = protocol.Error(code=protocol.ErrorCode.SCHEMA_MISMATCH, ref_id=0x01, ref_seq=0, detail=0x5678)
    session, _, _, close = _setup(ready=None, before_ready=(refusal,))
    with pytest.raises(HandshakeError, match=r"refused this host's schema .* ends in 0x5678"):
        session.handshake(timeout_s=1.0)
    close()


def test_a_robots_version_report_is_not_the_gateways() -> None:
    """README, The robot's READY on the radio: ERROR(version_mismatch, ref_id=0x02, detail=robot)."""
    robot = protocol.Error(code=protocol.ErrorCode.VERSION_MISMATCH, ref_id=0x02, ref_seq=0, detail=3)
    session, _, _, close = _setup(ready=_ready(), before_ready=(robot,))
    assert session.handshake(timeout_s=1.0).schema_hash == protocol.SCHEMA_HASH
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


# -- the lockstep wait (wait_tick) against the gateway's host policy, in one thread -----------------

ROBOTS = [1, 2, 3, 4]


def _lockstep(url: str, timeout_s: float = 2.0) -> tuple[GatewaySession, object]:
    transport = open_transport(url)
    session = GatewaySession(transport, SimClock(), robots=ROBOTS)
    session.handshake(timeout_s=timeout_s)
    inner = getattr(transport, "inner", transport)
    return session, inner.gateway  # type: ignore[attr-defined]


def _tick(session: GatewaySession, seq: int) -> list[protocol.Message]:
    session.send(protocol.Command(robot=r, seq=seq, duty_left=30, duty_right=30, flags=1, expiry_ms=100)
                 for r in ROBOTS)
    return session.wait_tick(timeout_s=1.0)


def test_wait_tick_returns_each_tick_up_to_its_marker() -> None:
    session, gw = _lockstep("sim://fault_free?clock=host")
    assert session.wait_tick(timeout_s=1.0) == []  # nothing sent yet: nothing to wait for
    for k in range(1, 6):
        got = _tick(session, k)
        # the marker of the tick that started at 10 (k - 1) ms (written when its radio work ends)
        assert isinstance(got[-1], protocol.LinkStats) and got[-1].uptime_ms // 10 == k - 1
        assert sum(isinstance(m, protocol.LinkStats) for m in got) == 1
    assert gw.counters["ticks"] == 5 and session.counters["tick_resends"] == 0  # type: ignore[attr-defined]


def test_wait_tick_resends_what_a_damaged_line_lost_and_every_tick_ends_once() -> None:
    url = "hostile:flip=1e-3,drop=2e-3,dup=2e-3,dropframe=5e-3,dupframe=0.02,garbage=0.03,seed=4:" \
          "sim://fault_free?clock=host"
    session, gw = _lockstep(url)
    for k in range(1, 301):
        got = _tick(session, k)
        markers = [m.uptime_ms for m in got if isinstance(m, protocol.LinkStats)]
        # exactly this tick's marker (the tick from 10 (k - 1) ms): stale and doubled ones are dropped
        assert [u // 10 for u in markers] == [k - 1]
    assert gw.counters["ticks"] == 300  # type: ignore[attr-defined]
    c = session.counters
    assert c["tick_resends"] > 20 and gw.counters["markers_resent"] > 0  # type: ignore[attr-defined]
    assert c["stale_markers"] > 0  # the line doubled some markers
    transport = session.transport
    assert session.decoder.errors == transport.rx.visible_errors  # type: ignore[attr-defined]
    assert gw.decoder.errors == transport.tx.visible_errors  # type: ignore[attr-defined]


def test_handshake_survives_a_badly_damaged_line_by_retrying() -> None:
    url = "hostile:flip=1e-3,dropframe=0.25,garbage=0.1,seed={}:sim://fault_free?clock=host"
    retries = 0
    for seed in range(6):  # 1 in 4 frames lost each way (and flips): a lost CONFIG once failed 2 starts in 3
        session, gw = _lockstep(url.format(seed), timeout_s=5.0)  # lab4.yaml's handshake time
        assert gw.counters["configs"] >= 1  # type: ignore[attr-defined]
        assert session.counters["config_sent"] == session.counters["config_retries"] + 1
        retries += session.counters["hello_retries"] + session.counters["config_retries"]
    assert retries > 0  # at 30 % lost frames some HELLO, READY, CONFIG or ERROR(ok) was lost


def test_a_config_lost_every_time_is_a_clear_error_within_the_handshake_time() -> None:
    session, fake, clock, close = _setup(ready=_ready())
    clock.advance_hooks[:] = [_answer_hello_only(fake)]  # CONFIG goes unanswered, every time
    with pytest.raises(HandshakeError, match=r"no answer to CONFIG within the handshake's 2 s \(\d+ sent\)"):
        session.handshake(timeout_s=2.0)
    assert clock.now() == pytest.approx(2.0, abs=0.02)  # one total bound, not one per message
    configs = sum(isinstance(m, protocol.Config) for m in fake.received)
    assert configs == session.counters["config_sent"] >= 4  # 0.1, 0.2, 0.4, 0.8 s, then every 0.8 s
    close()


def _answer_hello_only(fake: FakeGateway) -> Callable[[float], None]:
    def step(_t: float) -> None:
        for msg in fake.decoder.feed(fake.end.read(0.0)):
            fake.received.append(msg)
            if isinstance(msg, protocol.Hello) and fake.ready is not None:
                fake.end.write(protocol.encode_frame(fake.ready))
    return step


def test_wait_tick_handles_a_gateway_reset_and_nacks_like_poll() -> None:
    session, gw = _lockstep("sim://fault_free?clock=host")
    _tick(session, 1)
    gw.reboot()  # type: ignore[attr-defined]  # the gateway rebooted: READY, and it forgot the team
    session.send([protocol.Command(robot=r, seq=2, duty_left=0, duty_right=0, flags=0, expiry_ms=100)
                  for r in (*ROBOTS, 9)])  # every one refused until the team is configured again
    got = session.wait_tick(timeout_s=1.0)
    assert session.gateway_resets == 1 and gw.counters["configs"] == 2  # type: ignore[attr-defined]
    assert gw.team() == [1, 2, 3, 4]  # type: ignore[attr-defined]
    assert session.counters["tick_resends"] >= 1  # the tick the reboot refused, sent again
    assert isinstance(got[-1], protocol.LinkStats) and got[-1].uptime_ms // 10 == 1
    refused = [m.detail for m in got  # the firmware: no team yet -> not_configured
               if isinstance(m, protocol.Error) and m.code == protocol.ErrorCode.NOT_CONFIGURED]
    assert sorted(refused) == [1, 2, 3, 4, 9]
    # the resend's NACK for robot 9 came after the marker: it is the next call's, not lost
    (late,) = session.poll()
    assert isinstance(late, protocol.Error) and late.detail == 9 and session.nacks[-1] == late
    assert len(session.nacks) == 6


def test_a_silent_gateway_is_link_lost_after_the_resends() -> None:
    from host.link import LinkLostError

    url = f"virtual://silent-{next(_names)}"
    host_end = open_transport(url)
    far = open_transport(url)
    session = GatewaySession(host_end, SimClock(), robots=ROBOTS)
    session.send([protocol.Command(robot=1, seq=1, duty_left=0, duty_right=0, flags=0, expiry_ms=100)])
    with pytest.raises(LinkLostError, match="did not finish its tick"):
        session.wait_tick(timeout_s=1.0)
    assert session.counters["tick_resends"] == 50
    assert far.read(0.0).count(b"\x00") == 51  # the tick and its 50 resends
    host_end.close()
    far.close()


def test_after_a_reconnect_the_new_session_waits_for_no_tick_the_old_one_left_unfinished() -> None:
    session, gw = _lockstep("sim://fault_free?clock=host")
    _tick(session, 1)
    # the old session's last tick reaches the gateway torn (robot 2's COMMAND lost), then the link drops
    session.transport.write(b"".join(
        protocol.encode_frame(protocol.Command(robot=r, seq=2, duty_left=0, duty_right=0, flags=0,
                                               expiry_ms=100)) for r in (1, 3, 4)))
    fresh = GatewaySession(session.transport, SimClock(), robots=ROBOTS)
    fresh.handshake(timeout_s=1.0)  # HELLO: the gateway drops the torn batch
    assert fresh.wait_tick(timeout_s=1.0) == []  # nothing of its own outstanding: no wait
    got = _tick(fresh, 3)
    assert isinstance(got[-1], protocol.LinkStats) and got[-1].uptime_ms // 10 == 1
    assert gw.counters["ticks"] == 2 and fresh.counters["tick_resends"] == 0  # type: ignore[attr-defined]


def test_a_refused_robot_address_is_reported_though_its_detail_is_not_the_robot() -> None:
    from host.link.session import RadioSettings

    url = f"virtual://session-{next(_names)}"
    host_end = open_transport(url)
    fake = FakeGateway(url, ready=_ready(), refuse=protocol.RobotAddress.MSG_ID)  # detail 0, as firmware
    clock = SimClock()
    clock.advance_hooks.append(fake.step)
    radio = RadioSettings(robot_addresses={2: b"abcde"})
    session = GatewaySession(host_end, clock, robots=ROBOTS, radio=radio)
    with pytest.raises(HandshakeError, match="refused ROBOT_ADDRESS: out_of_range"):
        session.handshake(timeout_s=1.0)
    assert clock.now() < 0.2  # refused at once, not retried to the timeout
    host_end.close()
    fake.end.close()
