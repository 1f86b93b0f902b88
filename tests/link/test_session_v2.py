"""The host's side of radio schedule v2 and of the version change: which schedule a session
runs, the COMMAND_BATCH frames it writes, TELEMETRY_V2 read back as TELEMETRY, and gateways of
the previous protocol version (served in v1) or an unknown one (named and refused).

A scripted gateway on a virtual transport, in simulated time.
"""

from __future__ import annotations

import itertools
import struct
from collections.abc import Callable

import pytest

import protocol
from host.config import LabConfigError, parse_lab_config
from host.link import open_transport
from host.link.errors import HandshakeError, IncompatibleGatewayError, LinkError
from host.link.session import GatewaySession, RadioSettings, UnitSealer, UplinkOpener, batch_frames
from host.runtime.clock import SimClock
from protocol import versions
from protocol.messages import CommandBatch, TelemetryV2
from protocol.radio_v2 import NO_ROBOT, batch_unpack

_names = itertools.count()
ROBOTS = [1, 2, 3, 4, 5, 6]


class ScriptedGateway:
    """Answers HELLO with READY and CONFIG with ERROR(ok), in the frames of ``version``; keeps
    what it decoded (frames of another version are only counted by its decoder)."""

    def __init__(self, url: str, version: int, schema_hash: int) -> None:
        self.end = open_transport(url)
        self.version = version
        self.decoder = protocol.FrameDecoder(version=version)
        self.ready = protocol.Ready(protocol_version=version, schema_hash=schema_hash, build_id=3,
                                    role=protocol.Role.GATEWAY, capabilities=protocol.Capabilities.RADIO,
                                    max_robots=16)
        self.received: list[protocol.Message] = []
        self.raw = b""

    def write(self, msg: protocol.Message) -> None:
        self.end.write(protocol.encode_frame(msg, version=self.version))

    def step(self, _t: float) -> None:
        data = self.end.read(0.0)
        self.raw += data
        for msg in self.decoder.feed(data):
            self.received.append(msg)
            if isinstance(msg, protocol.Hello):
                self.write(self.ready)
            elif isinstance(msg, protocol.Config):
                self.write(protocol.Error(code=protocol.ErrorCode.OK, ref_id=msg.MSG_ID, ref_seq=0, detail=0))
        # a frame of another version: answered with READY, as the firmware does (gateway.cpp)
        if self.decoder.counters["version"]:
            self.decoder.counters["version"] = 0
            self.write(self.ready)


def _setup(version: int = protocol.PROTOCOL_VERSION, schema_hash: int = protocol.SCHEMA_HASH,
           schedule: str = "auto", seal: UnitSealer | None = None,
           open_uplink: UplinkOpener | None = None,
           warmup: int = 0) -> tuple[GatewaySession, ScriptedGateway, SimClock, Callable[[], None]]:
    url = f"virtual://session-v2-{next(_names)}"
    host_end = open_transport(url)
    gw = ScriptedGateway(url, version, schema_hash)
    clock = SimClock()
    clock.advance_hooks.append(gw.step)
    session = GatewaySession(host_end, clock, ROBOTS, RadioSettings(schedule=schedule), seal=seal,
                             open_uplink=open_uplink, v1_warmup_ticks=warmup)

    def close() -> None:
        host_end.close()
        gw.end.close()

    return session, gw, clock, close


def _commands(seq: int, robots: list[int] = ROBOTS) -> list[protocol.Command]:
    return [protocol.Command(robot=r, seq=seq, duty_left=10 * r, duty_right=-10 * r,
                             flags=int(protocol.CommandFlags.ENABLE), expiry_ms=100) for r in robots]


def _sent(session: GatewaySession, gw: ScriptedGateway, clock: SimClock,
          msgs: list[protocol.Message]) -> list[protocol.Message]:
    n = len(gw.received)
    session.send(msgs)
    clock.sleep_until(clock.now() + 0.01)
    return gw.received[n:]


def test_a_v2_gateway_gets_one_batch_frame_per_four_robots() -> None:
    session, gw, clock, close = _setup()
    session.handshake(timeout_s=2.0)
    assert session.schedule == "v2" and session.wire_version == protocol.PROTOCOL_VERSION == 2
    got = _sent(session, gw, clock, _commands(41))  # type: ignore[arg-type]
    assert [type(m) for m in got] == [CommandBatch, CommandBatch]
    units = []
    for k, m in enumerate(got):
        first, cells = batch_unpack(m.pack())
        assert first == (k == 0)
        units += cells
    assert [u.robot if u else NO_ROBOT for u in units] == [1, 2, 3, 4, 5, 6, NO_ROBOT, NO_ROBOT]
    u3 = units[2]
    assert u3 is not None
    assert (u3.duty_left, u3.duty_right, u3.expiry_ms) == (30, -30, 100)
    assert u3.ctr_lo == 41 and u3.tag == bytes(4)  # the unauthenticated trailer: seq, zero tag
    assert session.counters["batches_sent"] == 2
    # four robots or fewer: one frame per tick (57 B payload, 64 B on the wire vs 4 x 16 B COMMANDs)
    got = _sent(session, gw, clock, _commands(42, [1, 2, 3]))  # type: ignore[arg-type]
    assert len(got) == 1 and isinstance(got[0], CommandBatch) and got[0].batch_flags == 1
    close()


def test_other_messages_go_out_as_they_are_next_to_the_batches() -> None:
    session, gw, clock, close = _setup()
    session.handshake(timeout_s=2.0)
    cfg = RadioSettings().config_messages(ROBOTS)[0]
    got = _sent(session, gw, clock, [cfg, *_commands(5, [2])])
    assert isinstance(got[0], protocol.Config) and isinstance(got[1], CommandBatch)
    close()


def test_schedule_v1_keeps_commands_on_a_v2_gateway() -> None:
    session, gw, clock, close = _setup(schedule="v1")
    session.handshake(timeout_s=2.0)
    assert session.schedule == "v1"
    got = _sent(session, gw, clock, _commands(7))  # type: ignore[arg-type]
    assert [m.robot for m in got if isinstance(m, protocol.Command)] == ROBOTS
    assert not any(isinstance(m, CommandBatch) for m in got)
    close()


def test_a_version_1_gateway_is_served_in_version_1_frames_with_the_v1_schedule() -> None:
    legacy = versions.LEGACY
    session, gw, clock, close = _setup(version=legacy.protocol_version, schema_hash=legacy.schema_hash)
    ready = session.handshake(timeout_s=2.0)
    assert ready.protocol_version == 1 and session.wire_version == 1 and session.schedule == "v1"
    # the v1 gateway decoded our HELLO (after the switch) and our CONFIG in its own frames
    assert any(isinstance(m, protocol.Hello) and m.protocol_version == 1 for m in gw.received)
    assert any(isinstance(m, protocol.Config) for m in gw.received)
    got = _sent(session, gw, clock, _commands(9))  # type: ignore[arg-type]
    assert [m.robot for m in got if isinstance(m, protocol.Command)] == ROBOTS
    session.estop()
    clock.sleep_until(clock.now() + 0.01)
    assert isinstance(gw.received[-1], protocol.Estop)
    close()


def test_schedule_v2_with_a_version_1_gateway_is_a_clear_error() -> None:
    legacy = versions.LEGACY
    session, _, _, close = _setup(version=1, schema_hash=legacy.schema_hash, schedule="v2")
    with pytest.raises(HandshakeError, match=r"gateway\.radio\.schedule is v2, but the gateway speaks "
                                             r"protocol version 1, which has only the v1 schedule"):
        session.handshake(timeout_s=2.0)
    close()


@pytest.mark.parametrize(("version", "schema_hash"), [(1, 0x12345678), (3, 0xABCDEF01), (2, 0x01020304)])
def test_an_unknown_version_or_schema_is_named_and_refused(version: int, schema_hash: int) -> None:
    session, _, _, close = _setup(version=version, schema_hash=schema_hash)
    with pytest.raises(IncompatibleGatewayError) as info:
        session.handshake(timeout_s=2.0)
    text = str(info.value)
    assert f"gateway speaks protocol v{version} (schema 0x{schema_hash:08X})" in text
    assert f"this host speaks v{protocol.PROTOCOL_VERSION} (schema 0x{protocol.SCHEMA_HASH:08X})" in text
    close()


def test_a_version_1_host_names_this_gateway_by_its_frozen_ready_prefix() -> None:
    """What an old host sees: our READY in version-2 frames, read with a version-1 decoder."""
    old = protocol.FrameDecoder(version=1)
    ready = protocol.Ready(protocol_version=2, schema_hash=protocol.SCHEMA_HASH, build_id=1,
                           role=protocol.Role.GATEWAY, capabilities=0, max_robots=16)
    assert old.feed(protocol.encode_frame(ready)) == []
    assert old.foreign_ready == (2, protocol.SCHEMA_HASH) and old.counters["version"] == 1


def _telemetry_v2(robot: int, seq: int) -> TelemetryV2:
    return TelemetryV2(robot=robot, seq=seq, timestamp_ms=1000 + seq, last_command_seq=seq, accel_x=1,
                       accel_y=-2, accel_z=16000, gyro_x=3, gyro_y=-4, gyro_z=5, encoder_left=-6,
                       encoder_right=7, battery=200, status=0, auth_failures=0, ctr_lo=seq,
                       tag=b"\x01\x02\x03\x04")


def test_telemetry_v2_is_read_as_the_telemetry_it_carries() -> None:
    session, gw, _, close = _setup()
    session.handshake(timeout_s=2.0)
    session.poll()
    gw.write(_telemetry_v2(3, 11))
    (t,) = session.poll()
    assert isinstance(t, protocol.Telemetry)
    assert t == protocol.Telemetry(robot=3, seq=11, timestamp_ms=1011, last_command_seq=11, accel_x=1,
                                   accel_y=-2, accel_z=16000, gyro_x=3, gyro_y=-4, gyro_z=5,
                                   encoder_left=-6, encoder_right=7, battery=200, status=0)
    close()


def test_the_open_hook_decides_which_uplinks_count() -> None:
    seen: list[tuple[int, bytes]] = []

    def open_uplink(robot: int, payload: bytes) -> bool:
        seen.append((robot, payload))
        return robot != 2  # robot 2's trailer is "bad"

    session, gw, _, close = _setup(open_uplink=open_uplink)
    session.handshake(timeout_s=2.0)
    session.poll()
    gw.write(_telemetry_v2(2, 1))
    gw.write(_telemetry_v2(4, 1))
    got = session.poll()
    assert [m.robot for m in got] == [4]  # type: ignore[attr-defined]
    assert session.counters["uplinks_refused"] == 1
    assert seen[0][0] == 2 and seen[0][1] == _telemetry_v2(2, 1).pack() and len(seen[0][1]) == 31
    close()


def test_the_seal_hook_writes_the_trailer() -> None:
    calls: list[tuple[int, bytes]] = []

    def seal(robot: int, unit: bytes) -> bytes:
        calls.append((robot, unit))
        return unit + struct.pack("<H", 500 + robot) + b"TAG!"

    session, gw, clock, close = _setup(seal=seal)
    session.handshake(timeout_s=2.0)
    (batch,) = _sent(session, gw, clock, _commands(3, [1, 4]))  # type: ignore[arg-type]
    _, units = batch_unpack(batch.pack())  # type: ignore[attr-defined]
    assert [(u.ctr_lo, u.tag) for u in units if u] == [(501, b"TAG!"), (504, b"TAG!")]
    assert calls[0] == (1, struct.pack("<BhhBH", 1, 10, -10, 1, 100))
    close()


def test_a_sealer_that_returns_the_wrong_length_is_a_clear_error() -> None:
    session, _, _, close = _setup(seal=lambda robot, unit: unit + b"\x00")
    session.handshake(timeout_s=2.0)
    with pytest.raises(LinkError, match="the unit sealer returned 9 bytes for robot 1, not 14"):
        session.send(_commands(1))
    close()


def test_an_unknown_schedule_is_refused_by_the_session_and_by_the_lab_file() -> None:
    with pytest.raises(HandshakeError, match="radio schedule 'v3'"):
        GatewaySession(open_transport(f"virtual://v2-bad-{next(_names)}"), SimClock(), [1],
                       RadioSettings(schedule="v3"))
    text = "robots: [1]\ngateway:\n  radio:\n    schedule: v3\n"
    with pytest.raises(LabConfigError, match=r"lab\.yaml:4: gateway\.radio\.schedule: must be one of "
                                             r"auto, v1, v2, got 'v3'"):
        parse_lab_config(text, "lab.yaml")
    # v1 is the default until the firmware images keep up with v2 (host/config.py RadioConfig)
    assert parse_lab_config("robots: [1]\n", "lab.yaml").radio_settings().schedule == "v1"


def test_the_batch_frames_are_the_reference_codecs_bytes() -> None:
    """host/link/session.batch_frames == protocol/radio_v2.batch_pack (the codec the golden vectors
    radio_v2.json pin for Python and C++), framed at this version."""
    from protocol.framing import build_frame
    from protocol.radio_v2 import MSG_COMMAND_BATCH, CommandUnit, batch_pack

    cmds = _commands(0xFFFF, [25, 0, 7, 12, 5])
    frames = batch_frames(cmds, None)
    units = [CommandUnit(c.robot, c.duty_left, c.duty_right, c.flags, c.expiry_ms, c.seq) for c in cmds]
    assert frames == [build_frame(2, MSG_COMMAND_BATCH, batch_pack(units[:4], True)),
                      build_frame(2, MSG_COMMAND_BATCH, batch_pack(units[4:], False))]
    assert batch_frames([], None) == []


def test_the_first_ticks_after_a_handshake_go_out_as_commands() -> None:
    """V1_WARMUP_TICKS: a robot left by an earlier session answers a stale v1 COMMAND with the seq
    it last applied (the mission continues from it); it answers a stale v2 unit with nothing."""
    from host.link.session import V1_WARMUP_TICKS

    session, gw, clock, close = _setup(warmup=V1_WARMUP_TICKS)
    session.handshake(timeout_s=2.0)
    kinds = [sorted({type(m).__name__ for m in _sent(session, gw, clock, _commands(k))})  # type: ignore[arg-type]
             for k in range(1, V1_WARMUP_TICKS + 3)]
    assert kinds == [["Command"]] * V1_WARMUP_TICKS + [["CommandBatch"]] * 2
    session.handshake(timeout_s=2.0)  # a new session: warm-up again
    assert isinstance(_sent(session, gw, clock, _commands(9))[0], protocol.Command)  # type: ignore[arg-type]
    close()


def test_a_keyed_team_is_driven_in_v2_even_when_the_schedule_says_v1() -> None:
    """Authentication exists only in schedule v2: keyed robots refuse v1 COMMANDs, so a session
    with a sealer takes v2 from a version-2 gateway even under the default schedule v1."""
    session, _, _, close = _setup(schedule="v1", seal=lambda robot, unit: unit + bytes(6))
    session.handshake(timeout_s=2.0)
    assert session.schedule == "v2"
    close()
    plain, _, _, close = _setup(schedule="v1")
    plain.handshake(timeout_s=2.0)
    assert plain.schedule == "v1"
    close()
