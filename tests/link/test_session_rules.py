"""host/link/session.py's timing rules, one per test, in simulated time (issue 20 survivors).

The module docstring promises the retry schedules: HELLO after 0.25 s, then 0.5 s, then every
1 s; CONFIG / ROBOT_ADDRESS after 0.1 s, then 0.2, 0.4, 0.8 s; a lockstep tick's COMMANDs resent
into a silence after 40 ms, 80, 160, ... then every 1 s (every 1 s for a firmware gateway), at
once after a damaged frame; and what arrived before a give-up is still delivered.  The older tests
only counted the frames, so a retry schedule could change shape without a failure.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable
from dataclasses import fields

import pytest

import protocol
from host.link import open_transport
from host.link.errors import HandshakeError, LinkLostError, NoGatewayError
from host.link.session import GatewaySession, RadioSettings
from host.runtime.clock import SimClock
from protocol import versions

_names = itertools.count()


def _ready(caps: int = protocol.Capabilities.RADIO) -> protocol.Ready:
    return protocol.Ready(protocol_version=protocol.PROTOCOL_VERSION, schema_hash=protocol.SCHEMA_HASH,
                          build_id=1, role=protocol.Role.GATEWAY, capabilities=caps, max_robots=12)


class _Recorder:
    """The far end of a virtual line: notes when each message reached it; answers HELLO (if asked)."""

    def __init__(self, url: str, answer_hello: bool, answer_config_after: int | None = None) -> None:
        self.end = open_transport(url)
        self.decoder = protocol.FrameDecoder()
        self.answer_hello = answer_hello
        self.answer_config_after = answer_config_after
        self.seen: list[tuple[float, protocol.Message]] = []

    def step(self, t: float) -> None:
        for msg in self.decoder.feed(self.end.read(0.0)):
            self.seen.append((t, msg))
            if isinstance(msg, protocol.Hello) and self.answer_hello:
                self.end.write(protocol.encode_frame(_ready()))
            n_configs = sum(isinstance(m, protocol.Config) for _, m in self.seen)
            if (isinstance(msg, protocol.Config) and self.answer_config_after is not None
                    and n_configs > self.answer_config_after):
                self.end.write(protocol.encode_frame(protocol.Error(
                    code=protocol.ErrorCode.OK, ref_id=msg.MSG_ID, ref_seq=0, detail=0)))

    def times(self, kind: type[protocol.Message]) -> list[float]:
        return [t for t, m in self.seen if isinstance(m, kind)]


def _session(**far: object) -> tuple[GatewaySession, _Recorder, SimClock]:
    url = f"virtual://rules-{next(_names)}"
    host_end = open_transport(url)
    rec = _Recorder(url, **far)  # type: ignore[arg-type]
    clock = SimClock()
    clock.advance_hooks.append(rec.step)
    return GatewaySession(host_end, clock, robots=[1, 2]), rec, clock


def _gaps(times: list[float]) -> list[float]:
    return [b - a for a, b in itertools.pairwise(times)]


def _about(gaps: list[float]) -> object:
    """The gaps as scheduled, give or take one 10 ms poll step (the session waits in such steps)."""
    return pytest.approx(gaps, abs=0.0101)


def test_hello_is_retried_after_a_quarter_second_then_half_then_every_second() -> None:
    session, rec, _ = _session(answer_hello=False)
    with pytest.raises(NoGatewayError, match=r"\(6 HELLO sent"):
        session.handshake(timeout_s=4.5)
    assert _gaps(rec.times(protocol.Hello)) == _about([0.25, 0.5, 1.0, 1.0, 1.0])
    assert session.counters["hellos_sent"] == 6 and session.counters["hello_retries"] == 5


def test_config_is_retried_after_a_tenth_then_doubling_up_to_0_8_s() -> None:
    session, rec, _ = _session(answer_hello=True, answer_config_after=6)  # the 7th CONFIG is answered
    session.handshake(timeout_s=10.0)
    assert _gaps(rec.times(protocol.Config)) == _about([0.1, 0.2, 0.4, 0.8, 0.8, 0.8])
    assert session.counters["config_sent"] == 7 and session.counters["config_retries"] == 6


def test_a_robot_address_gets_its_own_retry_schedule_after_the_config() -> None:
    url = f"virtual://rules-{next(_names)}"
    host_end = open_transport(url)
    rec = _Recorder(url, answer_hello=True, answer_config_after=0)
    clock = SimClock()
    clock.advance_hooks.append(rec.step)
    radio = RadioSettings(robot_addresses={2: b"abcde"})
    session = GatewaySession(host_end, clock, robots=[1, 2], radio=radio)
    with pytest.raises(HandshakeError, match=r"no answer to ROBOT_ADDRESS within the handshake's 1\.6 s"):
        session.handshake(timeout_s=1.6)  # ROBOT_ADDRESS is never answered by this gateway
    # its schedule starts afresh at 0.1 s (not where the CONFIG's left off)
    assert _gaps(rec.times(protocol.RobotAddress))[:4] == _about([0.1, 0.2, 0.4, 0.8])


class _Line:
    """A transport whose reads never wait: each read returns the next scripted chunk (or nothing)."""

    url = "script://line"

    def __init__(self, chunks: list[bytes]) -> None:
        self.chunks = list(chunks)
        self.written: list[bytes] = []
        self.bytes_read = 0

    def read(self, timeout: float = 0.0) -> bytes:
        data = self.chunks.pop(0) if self.chunks else b""
        self.bytes_read += len(data)
        return data

    def write(self, data: bytes) -> None:
        self.written.append(bytes(data))


COMMAND = protocol.Command(robot=1, seq=1, duty_left=0, duty_right=0, flags=0, expiry_ms=100)


def _ticking(chunks: list[bytes], caps: int) -> tuple[GatewaySession, _Line]:
    line = _Line(chunks)
    session = GatewaySession(line, SimClock(), robots=[1])  # type: ignore[arg-type]
    session.ready = _ready(caps)
    session.read_timeout = 0.01  # reads of 10 ms (this line returns at once: simulated)
    session.send([COMMAND])
    return session, line


def test_an_emulated_gateways_tick_is_resent_after_40_80_160_ms_then_every_second() -> None:
    session, line = _ticking([], protocol.Capabilities.RADIO | protocol.Capabilities.EMULATED)
    with pytest.raises(LinkLostError, match=r"3\.0 s without a byte, 6 resend\(s\)"):
        session.wait_tick(timeout_s=3.0)  # 300 silent reads of 10 ms
    # resends after 4, 8, 16, 32, 64 and then 100 quiet reads (cumulative 4, 12, 28, 60, 124, 224)
    frame = protocol.encode_frame(COMMAND)
    assert line.written == [frame] * 7
    assert session.counters["tick_resends"] == 6


def test_a_firmware_gateways_tick_is_resent_every_second_only() -> None:
    session, line = _ticking([], protocol.Capabilities.RADIO)
    with pytest.raises(LinkLostError, match=r"3\.0 s without a byte, 2 resend\(s\)"):
        session.wait_tick(timeout_s=3.0)
    assert len(line.written) == 3


def test_a_damaged_frame_makes_the_next_quiet_read_resend() -> None:
    garbage = b"\x05\x01\x02\x03\x00"  # a frame that fails its CRC: counted by the decoder
    # the first read is wait_tick's poll (nothing yet); the damaged frame comes on the next
    session, line = _ticking([b"", garbage], protocol.Capabilities.RADIO | protocol.Capabilities.EMULATED)
    with pytest.raises(LinkLostError, match=r"0\.1 s without a byte, 2 resend\(s\)"):
        session.wait_tick(timeout_s=0.1)
    assert session.decoder.errors == 1
    # a read brought the damaged frame, the next is quiet -> resend at once; then the back-off goes on
    # at 8 quiet reads (the first resend was the 40 ms one) -> the second resend, at 90 ms
    assert len(line.written) == 3


def test_what_arrived_before_a_give_up_is_delivered_by_the_next_poll() -> None:
    tele = protocol.Telemetry(robot=1, seq=5, timestamp_ms=70, last_command_seq=1, accel_x=0, accel_y=0,
                              accel_z=0, gyro_x=0, gyro_y=0, gyro_z=0, encoder_left=0, encoder_right=0,
                              battery=120, status=0)
    session, _ = _ticking([protocol.encode_frame(tele)], protocol.Capabilities.RADIO)
    with pytest.raises(LinkLostError):
        session.wait_tick(timeout_s=0.5)
    assert session.poll() == [tele]
    assert session.poll() == []


def test_a_reset_gateways_reconfiguration_is_retried_with_back_off_until_acknowledged() -> None:
    line = _Line([protocol.encode_frame(_ready())])  # the gateway rebooted: a READY after the handshake
    clock = SimClock()
    session = GatewaySession(line, clock, robots=[1])  # type: ignore[arg-type]
    session.ready = _ready()
    assert session.poll() == []
    assert session.gateway_resets == 1
    sent_at: list[float] = [clock.now()]
    configs = protocol.encode_frame(session.radio.config_messages([1])[0])
    assert line.written == [configs]
    for _ in range(300):  # 3 s of polls, 10 ms apart, nothing answers
        clock.spend(0.01)
        before = len(line.written)
        session.poll()
        if len(line.written) > before:
            sent_at.append(clock.now())
    assert _gaps(sent_at)[:5] == _about([0.1, 0.2, 0.4, 0.8, 0.8])
    assert session.counters["config_retries"] == len(sent_at) - 1
    # ERROR(ok) for CONFIG: the retries stop
    ok = protocol.Error(code=protocol.ErrorCode.OK, ref_id=protocol.Config.MSG_ID, ref_seq=0, detail=0)
    line.chunks.append(protocol.encode_frame(ok))
    session.poll()
    n = len(line.written)
    for _ in range(200):
        clock.spend(0.01)
        session.poll()
    assert len(line.written) == n


TELE = protocol.Telemetry(robot=1, seq=5, timestamp_ms=70, last_command_seq=1, accel_x=0, accel_y=0,
                          accel_z=0, gyro_x=0, gyro_y=0, gyro_z=0, encoder_left=0, encoder_right=0,
                          battery=120, status=0)


def test_ordinary_traffic_does_not_hurry_the_resend() -> None:
    # a TELEMETRY (no damage, no NACK), then silence: the resend waits the full 4 quiet reads
    session, line = _ticking([b"", protocol.encode_frame(TELE)],
                             protocol.Capabilities.RADIO | protocol.Capabilities.EMULATED)
    with pytest.raises(LinkLostError, match=r"without a byte, 0 resend\(s\)"):
        session.wait_tick(timeout_s=0.03)
    assert len(line.written) == 1


def test_a_nack_makes_the_next_quiet_read_resend() -> None:
    nack = protocol.Error(code=protocol.ErrorCode.UNKNOWN_ROBOT, ref_id=protocol.Command.MSG_ID,
                          ref_seq=1, detail=1)
    session, line = _ticking([b"", protocol.encode_frame(nack)],
                             protocol.Capabilities.RADIO | protocol.Capabilities.EMULATED)
    with pytest.raises(LinkLostError, match=r"1 resend\(s\)"):
        session.wait_tick(timeout_s=0.03)
    assert len(line.written) == 2 and session.nacks == [nack]


def test_bytes_that_never_bring_the_marker_give_up_and_keep_what_came() -> None:
    class Chatty(_Line):
        def read(self, timeout: float = 0.0) -> bytes:
            return protocol.encode_frame(TELE)  # forever, and never a LINK_STATS

    line = Chatty([])
    session = GatewaySession(line, SimClock(), robots=[1])  # type: ignore[arg-type]
    session.ready = _ready()
    session.send([COMMAND])
    with pytest.raises(LinkLostError, match=r"its tick: \d\.\d s of bytes without its LINK_STATS"):
        session.wait_tick(timeout_s=0.001)  # gives up after 10 x 1 ms of (wall) time with bytes
    kept = session.poll()
    assert len(kept) > 1 and all(m == TELE for m in kept)


def test_null_seal_is_the_seq_and_a_zero_tag() -> None:
    from host.link.session import null_seal

    unit = bytes(range(8))
    assert null_seal(0x12345)(7, unit) == unit + bytes([0x45, 0x23, 0, 0, 0, 0])
    assert null_seal(2)(1, b"") == bytes([2, 0, 0, 0, 0, 0])


def test_estop_in_v2_with_a_sealer_adds_one_sealed_estop_unit_per_robot() -> None:
    from protocol.radio_v2 import batch_unpack

    sealed: list[tuple[int, bytes]] = []

    def seal(robot: int, unit: bytes) -> bytes:
        sealed.append((robot, unit))
        return unit + b"\x09\x00TAG!"

    line = _Line([])
    session = GatewaySession(line, SimClock(), robots=[3, 1], seal=seal)  # type: ignore[arg-type]
    session.schedule = "v2"
    session.estop(reason=4)
    (data,) = line.written
    msgs = protocol.FrameDecoder().feed(data)
    assert msgs[0] == protocol.Estop(reason=4)  # the gateway's own ESTOP first (legacy robots obey it)
    (batch,) = msgs[1:]
    first, units = batch_unpack(batch.pack())
    assert first
    stop = int(protocol.CommandFlags.ESTOP)
    assert [(u.robot, u.duty_left, u.duty_right, u.flags, u.expiry_ms, u.ctr_lo, u.tag)
            for u in units if u] == [(1, 0, 0, stop, 1000, 9, b"TAG!"), (3, 0, 0, stop, 1000, 9, b"TAG!")]
    assert [r for r, _ in sealed] == [1, 3]


def test_estop_without_a_sealer_or_in_v1_is_the_plain_estop_only() -> None:
    for schedule, seal in (("v2", None), ("v1", lambda robot, unit: unit + bytes(6))):
        line = _Line([])
        session = GatewaySession(line, SimClock(), robots=[1, 2], seal=seal)  # type: ignore[arg-type]
        session.schedule = schedule
        session.estop()
        assert line.written == [protocol.encode_frame(protocol.Estop(reason=0))]


def test_configure_resends_the_configuration_within_its_own_timeout() -> None:
    session, rec, clock = _session(answer_hello=True, answer_config_after=0)
    session.handshake(timeout_s=2.0)
    before = len(rec.times(protocol.Config))
    session.configure()
    assert len(rec.times(protocol.Config)) == before + 1
    rec.answer_config_after = None  # from now on the gateway stays silent
    start = clock.now()
    with pytest.raises(HandshakeError, match=r"no answer to CONFIG within the handshake's 1 s"):
        session.configure()
    assert clock.now() - start == pytest.approx(1.0, abs=0.011)


# -- what counts as an answer, the READY checks, counters that add up ------------------------------

class _Gateway:
    """A far end that answers each message it decodes with ``answer(msg)`` (a list of messages)."""

    def __init__(self, url: str, answer: Callable[[protocol.Message], list[protocol.Message]]) -> None:
        self.end = open_transport(url)
        self.decoder = protocol.FrameDecoder()
        self.answer = answer
        self.seen: list[protocol.Message] = []

    def step(self, _t: float) -> None:
        for msg in self.decoder.feed(self.end.read(0.0)):
            self.seen.append(msg)
            self.end.write(b"".join(protocol.encode_frame(m) for m in self.answer(msg)))


def _ok(ref_id: int, detail: int = 0) -> protocol.Error:
    return protocol.Error(code=protocol.ErrorCode.OK, ref_id=ref_id, ref_seq=0, detail=detail)


def _with(answer: Callable[[protocol.Message], list[protocol.Message]], robots: list[int] | None = None,
          **kw: object) -> tuple[GatewaySession, _Gateway, SimClock]:
    url = f"virtual://rules-{next(_names)}"
    host_end = open_transport(url)
    gw = _Gateway(url, answer)
    clock = SimClock()
    clock.advance_hooks.append(gw.step)
    return GatewaySession(host_end, clock, robots=robots or [1, 2], **kw), gw, clock  # type: ignore[arg-type]


def _hello_then(config_answer: Callable[[protocol.Message], list[protocol.Message]],
                ready: protocol.Ready | None = None) -> Callable[[protocol.Message], list[protocol.Message]]:
    def answer(msg: protocol.Message) -> list[protocol.Message]:
        if isinstance(msg, protocol.Hello):
            return [ready or _ready()]
        if isinstance(msg, (protocol.Config, protocol.RobotAddress)):
            return config_answer(msg)
        return []
    return answer


def test_an_ok_for_another_message_does_not_answer_the_config() -> None:
    session, gw, _ = _with(_hello_then(lambda m: [_ok(protocol.RobotAddress.MSG_ID)]))
    refusal = r"no answer to CONFIG within the handshake's 1 s \((\d+) sent\)"
    with pytest.raises(HandshakeError, match=refusal) as info:
        session.handshake(timeout_s=1.0)
    sent = sum(isinstance(m, protocol.Config) for m in gw.seen)
    assert f"({sent} sent)" in str(info.value) and sent >= 4
    assert session.counters["config_sent"] == sent and session.counters["config_retries"] == sent - 1


def test_a_robot_address_is_answered_only_by_an_ok_naming_its_robot() -> None:
    radio = RadioSettings(robot_addresses={2: b"abcde"})

    def wrong_robot(m: protocol.Message) -> list[protocol.Message]:
        return [_ok(m.MSG_ID, detail=1 if isinstance(m, protocol.RobotAddress) else 0)]

    session, _, _ = _with(_hello_then(wrong_robot), radio=radio)
    with pytest.raises(HandshakeError, match="no answer to ROBOT_ADDRESS"):
        session.handshake(timeout_s=1.0)

    def right_robot(m: protocol.Message) -> list[protocol.Message]:
        return [_ok(m.MSG_ID, detail=2 if isinstance(m, protocol.RobotAddress) else 0)]

    session, _, _ = _with(_hello_then(right_robot), radio=radio)
    session.handshake(timeout_s=1.0)
    assert session.counters["config_retries"] == 0


def test_other_traffic_in_the_same_read_does_not_hide_the_answer() -> None:
    session, _, _ = _with(_hello_then(lambda m: [TELE, _ok(m.MSG_ID)]))
    session.handshake(timeout_s=1.0)
    assert session.counters["config_retries"] == 0


def test_a_ready_from_a_robot_is_refused_by_name() -> None:
    ready = protocol.Ready(protocol_version=protocol.PROTOCOL_VERSION, schema_hash=protocol.SCHEMA_HASH,
                           build_id=1, role=protocol.Role.ROBOT, capabilities=0, max_robots=0)
    session, _, _ = _with(_hello_then(lambda m: [_ok(m.MSG_ID)], ready=ready))
    refusal = r"^virtual://rules-\d+: the device says it is a robot, not a gateway$"
    with pytest.raises(HandshakeError, match=refusal):
        session.handshake(timeout_s=1.0)


def test_the_gateways_robot_limit_is_inclusive() -> None:
    def ready(n: int) -> protocol.Ready:
        return protocol.Ready(protocol_version=protocol.PROTOCOL_VERSION, schema_hash=protocol.SCHEMA_HASH,
                              build_id=1, role=protocol.Role.GATEWAY, capabilities=0, max_robots=n)

    session, _, _ = _with(_hello_then(lambda m: [_ok(m.MSG_ID)], ready=ready(2)), robots=[1, 2])
    session.handshake(timeout_s=1.0)  # 2 robots on a gateway of 2: fine
    session, _, _ = _with(_hello_then(lambda m: [_ok(m.MSG_ID)], ready=ready(2)), robots=[1, 2, 3])
    with pytest.raises(HandshakeError,
                       match=r"the gateway schedules at most 2 robots, the configuration has 3$"):
        session.handshake(timeout_s=1.0)


def test_a_keyed_team_on_a_version_1_gateway_is_refused() -> None:
    legacy = versions.LEGACY
    ready = protocol.Ready(protocol_version=legacy.protocol_version, schema_hash=legacy.schema_hash,
                           build_id=1, role=protocol.Role.GATEWAY, capabilities=0, max_robots=8)
    url = f"virtual://rules-{next(_names)}"
    host_end = open_transport(url)
    far = open_transport(url)
    decoder = protocol.FrameDecoder(version=legacy.protocol_version)

    def step(_t: float) -> None:  # a version-1 gateway: READY for a HELLO in either framing
        msgs = decoder.feed(far.read(0.0))
        if decoder.counters["version"] or any(isinstance(m, protocol.Hello) for m in msgs):
            decoder.counters["version"] = 0
            far.write(protocol.encode_frame(ready, version=legacy.protocol_version))

    clock = SimClock()
    clock.advance_hooks.append(step)
    session = GatewaySession(host_end, clock, robots=[1], seal=lambda robot, unit: unit + bytes(6))
    # schedule "v1" (the default) with a sealer means v2, which a version-1 gateway does not have
    with pytest.raises(HandshakeError, match=r"gateway\.radio\.schedule is v2, but the gateway speaks "
                                             r"protocol version 1"):
        session.handshake(timeout_s=1.0)


def _reset_session(robot_addresses: dict[int, bytes] | None = None) -> tuple[GatewaySession, _Line, SimClock]:
    line = _Line([])
    clock = SimClock()
    radio = RadioSettings(robot_addresses=robot_addresses or {})
    session = GatewaySession(line, clock, robots=[1, 2], radio=radio)  # type: ignore[arg-type]
    session.ready = _ready()
    return session, line, clock


def _polls(session: GatewaySession, clock: SimClock, seconds: float) -> None:
    for _ in range(round(seconds / 0.01)):
        clock.spend(0.01)
        session.poll()


def test_counters_add_up_over_two_resets() -> None:
    session, line, clock = _reset_session()
    for _ in range(2):
        line.chunks.append(protocol.encode_frame(_ready()))
        session.poll()
    assert session.gateway_resets == 2
    assert session.counters["config_sent"] == 2  # one CONFIG per reset (no ROBOT_ADDRESS here)
    _polls(session, clock, 0.35)  # unanswered: retried at 0.1 and 0.3 s
    assert session.counters["config_sent"] == 4 and session.counters["config_retries"] == 2


def test_a_refusal_does_not_acknowledge_the_reconfiguration() -> None:
    session, line, clock = _reset_session()
    line.chunks.append(protocol.encode_frame(_ready()))
    session.poll()
    refusal = protocol.Error(code=protocol.ErrorCode.OUT_OF_RANGE, ref_id=protocol.Config.MSG_ID, ref_seq=0,
                             detail=0)
    line.chunks.append(protocol.encode_frame(refusal))
    assert session.poll() == [refusal] and session.nacks == [refusal]
    n = len(line.written)
    _polls(session, clock, 0.2)
    assert len(line.written) > n  # still retried


def test_an_ok_for_the_config_leaves_the_robot_address_pending() -> None:
    session, line, clock = _reset_session({2: b"abcde"})
    line.chunks.append(protocol.encode_frame(_ready()))
    session.poll()
    assert session.counters["config_sent"] == 2  # CONFIG and ROBOT_ADDRESS
    line.chunks.append(protocol.encode_frame(_ok(protocol.Config.MSG_ID)))
    session.poll()
    line.written.clear()
    _polls(session, clock, 0.15)
    (resent,) = line.written
    assert protocol.FrameDecoder().feed(resent) == [protocol.RobotAddress(robot=2, address=b"abcde")]
    line.chunks.append(protocol.encode_frame(_ok(protocol.RobotAddress.MSG_ID, detail=2)))
    session.poll()
    line.written.clear()
    _polls(session, clock, 2.0)
    assert line.written == []


def test_stale_markers_are_all_counted() -> None:
    stats = protocol.LinkStats(**{f.name: 0 for f in fields(protocol.LinkStats)})
    marker = protocol.encode_frame(dataclasses.replace(stats, uptime_ms=10))
    session, _ = _ticking([marker], protocol.Capabilities.RADIO)
    assert session.wait_tick(timeout_s=1.0)[-1].uptime_ms == 10  # type: ignore[attr-defined]
    session.send([COMMAND])
    later = protocol.encode_frame(dataclasses.replace(stats, uptime_ms=20))
    session.transport.chunks += [marker, marker, later]  # type: ignore[attr-defined]
    got = session.wait_tick(timeout_s=1.0)
    assert [m.uptime_ms for m in got] == [20]  # type: ignore[attr-defined]
    assert session.counters["stale_markers"] == 2


def test_refused_uplinks_are_each_counted_and_do_not_hide_what_follows() -> None:
    from protocol.messages import TelemetryV2

    base = {f.name for f in fields(protocol.Telemetry)}
    # the TELEMETRY fields, then the trailer's (ctr_lo, tag, and any counter the v2 frame adds: 0)
    v2 = TelemetryV2(**{f.name: getattr(TELE, f.name) if f.name in base else b"\x01\x02\x03\x04"
                        if f.name == "tag" else 0 for f in fields(TelemetryV2)})
    line = _Line([protocol.encode_frame(v2) * 2 + protocol.encode_frame(TELE)])
    session = GatewaySession(line, SimClock(), robots=[1],  # type: ignore[arg-type]
                             open_uplink=lambda robot, payload: False)
    assert session.poll() == [TELE]
    assert session.counters["uplinks_refused"] == 2


def test_after_a_reset_a_v2_session_warms_up_with_commands_again() -> None:
    line = _Line([])
    session = GatewaySession(line, SimClock(), robots=[1], radio=RadioSettings(schedule="v2"),  # type: ignore[arg-type]
                             v1_warmup_ticks=1)
    session.ready = _ready()
    session.schedule = "v2"
    session._warmup = 0  # the handshake's warm-up is over
    session.send([COMMAND])
    assert protocol.FrameDecoder().feed(line.written[-1])[0].MSG_ID == protocol.messages.CommandBatch.MSG_ID
    line.chunks.append(protocol.encode_frame(_ready()))  # the gateway rebooted
    session.poll()
    session.send([COMMAND])
    assert protocol.FrameDecoder().feed(line.written[-1]) == [COMMAND]  # the warm-up tick: a COMMAND
    session.send([COMMAND])
    assert protocol.FrameDecoder().feed(line.written[-1])[0].MSG_ID == protocol.messages.CommandBatch.MSG_ID
