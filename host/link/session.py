"""The gateway session: the handshake, the radio configuration, and message traffic.

Handshake (protocol/README.md): the host sends HELLO until READY arrives (an Arduino resets
when its port opens, so the host never trusts a fixed delay), checks the protocol version and
schema hash, then sends CONFIG and one ROBOT_ADDRESS per robot and waits for ERROR(ok) after
each.  Every step is retried with backoff -- HELLO after 0.25 s, then 0.5 s, then every 1 s;
CONFIG and ROBOT_ADDRESS after 0.1 s, then 0.2, 0.4, 0.8 s -- and the whole handshake is
bounded by one total time (the lab config's ``gateway.handshake_timeout_s``).  A lost or
damaged frame on the way there or back only costs a retry; each is counted in
:attr:`GatewaySession.counters`.  Waiting goes through the injected clock, so the same code
runs on the wall clock against a real gateway and in simulated lockstep against the emulator.

After the handshake every read of the link goes through the session:

* :meth:`GatewaySession.poll` decodes what arrived (wall clock and in-process lockstep);
* :meth:`GatewaySession.wait_tick` waits for the gateway's tick in lockstep over a stream:
  it returns the messages up to and including the tick's LINK_STATS (the tick marker) and
  resends the tick's COMMANDs while the line stays quiet (protocol/README.md, "Lockstep
  over a stream").

Radio schedule (protocol/README.md, "Radio leg v2"): after the handshake :attr:`GatewaySession.
schedule` is ``"v2"`` or ``"v1"``, chosen by ``RadioSettings.schedule`` (the lab file's
``gateway.radio.schedule``): ``auto`` takes v2 when the gateway's READY says a protocol version
that has it (:mod:`protocol.versions`), ``v1`` / ``v2`` insist (``v2`` with a version-1 gateway is
a HandshakeError).  In v2, :meth:`GatewaySession.send` turns the tick's COMMANDs into
COMMAND_BATCH frames (4 units each, FIRST on the first, one frame for up to 4 robots; the first
:data:`V1_WARMUP_TICKS` ticks after a handshake still go as COMMANDs) and every
TELEMETRY_V2 received is passed on as the TELEMETRY it carries, after the ``open`` hook accepted
its trailer, so the rest of the host sees the same messages in either schedule.  A gateway of
protocol version 1 (:data:`protocol.versions.LEGACY`) is spoken to in version-1 frames and the v1
schedule.

Both handle what the link says on the way: a READY seen again means the gateway reset (the
session re-sends the configuration, retried until acknowledged, and counts
``gateway_resets``); an ERROR other than ok is kept in :attr:`GatewaySession.nacks` and passed on.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, fields

import protocol
import protocol.messages
from host.link.errors import (
    HandshakeError,
    IncompatibleGatewayError,
    LinkError,
    LinkLostError,
    NoGatewayError,
)
from host.link.transport import Transport
from host.runtime.clock import Clock
from protocol import versions
from protocol.framing import build_frame
from protocol.radio_v2 import BATCH_FIRST, BATCH_UNITS, MSG_COMMAND_BATCH, NO_ROBOT, UNIT_SIZE

HELLO_INTERVAL_S = 0.25  # the first HELLO retry; doubles up to HELLO_INTERVAL_MAX_S
HELLO_INTERVAL_MAX_S = 1.0
CONFIG_RETRY_S = 0.1  # the first CONFIG / ROBOT_ADDRESS retry; doubles up to CONFIG_RETRY_MAX_S
CONFIG_RETRY_MAX_S = 0.8
POLL_STEP_S = 0.01
#: wait_tick reads the line in steps of at most this long (the session's read_timeout if shorter)
TICK_READ_STEP_S = 0.01
#: wait_tick resends the tick's COMMANDs after this many reads in a row brought no byte (40 ms of
#: a quiet stream; one read when a damaged frame or a NACK came meanwhile).  The emulator's
#: lockstep gateway ignores copies by design, so a resend that was not needed costs nothing but
#: bytes.  A gateway that ticks on its own clock (the firmware, also in simavr's lockstep
#: harness) never waits for a COMMAND: only a lost marker needs a resend there, so it gets one
#: after 1 s of silence, and a slow harness is not sent copies it does not need.
TICK_RESEND_QUIET_READS = 4
TICK_RESEND_QUIET_READS_FIRMWARE = 100
TICK_MAX_RESENDS = 50  # in-process (reads that never wait) wait_tick gives up after this many resends
#: in v2, the first ticks after a handshake (or a gateway reset) still go out as COMMANDs (v1): a
#: robot left by an earlier session drops a command whose seq is not newer in either schedule,
#: but only v1 answers it (the ACK payload names the seq it last applied, which the mission
#: continues from: host/runtime/mission.py); a v2 robot sends no UPLINK for a unit it refused
V1_WARMUP_TICKS = 2

COUNTER_NAMES = (
    "hellos_sent",  # every HELLO written
    "hello_retries",  # HELLOs after the first of a handshake
    "config_sent",  # every CONFIG and ROBOT_ADDRESS written
    "config_retries",  # CONFIG / ROBOT_ADDRESS written again for want of an answer
    "gateway_resets",  # READY seen after the handshake
    "tick_resends",  # lockstep ticks' COMMANDs written again (wait_tick)
    "stale_markers",  # LINK_STATS of a tick already seen (a re-sent or duplicated marker)
    "batches_sent",  # v2: COMMAND_BATCH frames written (resends not counted)
    "uplinks_refused",  # v2: TELEMETRY_V2 whose trailer the open hook refused (dropped)
)

#: radio schedules a host can ask for (RadioSettings.schedule, the lab's gateway.radio.schedule)
RADIO_SCHEDULES = ("auto", "v1", "v2")
#: seals one command unit: (robot, the unit's 8 bytes robot..expiry_ms) -> the 14-byte unit with
#: its trailer (host/link/auth.py plugs the CMAC here)
UnitSealer = Callable[[int, bytes], bytes]
#: opens one TELEMETRY_V2: (robot, its 30-byte payload) -> accepted
UplinkOpener = Callable[[int, bytes], bool]
_UNIT_BODY = struct.Struct("<BhhBH")
_NULL_UNIT = struct.Struct("<BhhBHH4x")  # the unit with null_seal's trailer
_EMPTY_UNIT = bytes([NO_ROBOT]) + bytes(UNIT_SIZE - 1)
_TELEMETRY_FIELDS = tuple(f.name for f in fields(protocol.Telemetry))


def null_seal(seq: int) -> Callable[[int, bytes], bytes]:
    """The unauthenticated trailer (the firmware's NullAuth, NOT secure): ctr_lo = the COMMAND's
    seq, a zero tag."""
    trailer = struct.pack("<H", seq & 0xFFFF) + b"\x00\x00\x00\x00"
    return lambda robot, unit: unit + trailer


def batch_frames(commands: list[protocol.Command], seal: UnitSealer | None,
                 version: int = protocol.PROTOCOL_VERSION) -> list[bytes]:
    """The COMMAND_BATCH frames of one tick's COMMANDs: units in the given order, 4 per frame,
    unused units robot 0xFF, FIRST on the first frame.  ``seal`` None: :func:`null_seal` with
    each COMMAND's seq."""
    units = []
    for c in commands:
        if seal is None:  # null_seal, inline (the hot path of every unauthenticated tick)
            units.append(_NULL_UNIT.pack(c.robot, c.duty_left, c.duty_right, c.flags, c.expiry_ms,
                                         c.seq & 0xFFFF))
            continue
        body = _UNIT_BODY.pack(c.robot, c.duty_left, c.duty_right, c.flags, c.expiry_ms)
        unit = seal(c.robot, body)
        if len(unit) != UNIT_SIZE:
            raise LinkError(f"the unit sealer returned {len(unit)} bytes for robot {c.robot}, "
                            f"not {UNIT_SIZE}")
        units.append(unit)
    frames = []
    for k in range(0, len(units), BATCH_UNITS):
        chunk = units[k:k + BATCH_UNITS]
        chunk += [_EMPTY_UNIT] * (BATCH_UNITS - len(chunk))
        payload = bytes([BATCH_FIRST if k == 0 else 0]) + b"".join(chunk)
        frames.append(build_frame(version, MSG_COMMAND_BATCH, payload))
    return frames


@dataclass(frozen=True)
class RadioSettings:
    """What CONFIG tells the gateway."""

    # defaults: protocol/definition.yaml `defaults:` (what the robot firmware is built with)
    channel: int = protocol.messages.DEFAULT_CHANNEL
    data_rate: int = protocol.messages.DEFAULT_DATA_RATE
    tick_us: int = protocol.messages.DEFAULT_TICK_US
    retries: int = protocol.messages.DEFAULT_RETRIES
    retry_delay: int = protocol.messages.DEFAULT_RETRY_DELAY
    address_base: bytes = protocol.messages.DEFAULT_ADDRESS_BASE
    robot_addresses: dict[int, bytes] = field(default_factory=dict)  # robot -> 5-byte address
    schedule: str = "v1"  # RADIO_SCHEDULES: auto = v2 when the gateway's version has it; a sealer forces v2

    def config_messages(self, robots: Iterable[int]) -> list[protocol.Message]:
        ids = sorted(set(robots))
        mask = 0
        for r in ids:
            mask |= 1 << r
        msgs: list[protocol.Message] = [
            protocol.Config(channel=self.channel, data_rate=int(self.data_rate), tick_us=self.tick_us,
                            retries=self.retries, retry_delay=self.retry_delay, robot_mask=mask,
                            address_base=self.address_base)
        ]
        for r in ids:
            if r in self.robot_addresses:
                msgs.append(protocol.RobotAddress(robot=r, address=self.robot_addresses[r]))
        return msgs


def _answers(ans: protocol.Error, msg: protocol.Message) -> bool:
    """Whether ERROR ``ans`` answers ``msg``: its ref_id, and for ROBOT_ADDRESS's ok its robot in
    ``detail`` (a refusal may carry another detail; firmware/src/logic/gateway.cpp)."""
    if ans.ref_id != msg.MSG_ID:
        return False
    ok = ans.code == protocol.ErrorCode.OK
    return not (ok and isinstance(msg, protocol.RobotAddress)) or ans.detail == msg.robot


class GatewaySession:
    """Owns the decoder and the traffic of one gateway link."""

    def __init__(self, transport: Transport, clock: Clock, robots: Iterable[int],
                 radio: RadioSettings | None = None, *, seal: UnitSealer | None = None,
                 open_uplink: UplinkOpener | None = None, v1_warmup_ticks: int = V1_WARMUP_TICKS) -> None:
        self.transport = transport
        self.clock = clock
        self.robots = sorted(set(robots))
        self.radio = radio or RadioSettings()
        if self.radio.schedule not in RADIO_SCHEDULES:
            raise HandshakeError(f"radio schedule {self.radio.schedule!r}: must be one of "
                                 f"{', '.join(RADIO_SCHEDULES)}")
        #: seals each v2 command unit (None: the unauthenticated trailer, null_seal)
        self.seal = seal
        #: checks each TELEMETRY_V2's trailer (None: accepted)
        self.open_uplink = open_uplink
        #: the protocol version of the frames written and read (the gateway's, after a handshake)
        self.wire_version = protocol.PROTOCOL_VERSION
        #: the radio schedule in force ("v1" until a handshake chose)
        self.schedule = "v1"
        self.v1_warmup_ticks = v1_warmup_ticks
        self._warmup = v1_warmup_ticks  # v2: ticks still sent as COMMANDs (V1_WARMUP_TICKS)
        self.decoder = protocol.FrameDecoder()
        self.ready: protocol.Ready | None = None
        self.nacks: list[protocol.Error] = []
        self.counters: dict[str, int] = dict.fromkeys(COUNTER_NAMES, 0)
        #: how long a read waits for bytes in wall time: 0 when the clock itself makes the
        #: gateway answer (in-process emulator), > 0 for a gateway in another process or device
        self.read_timeout = 0.0
        #: wall seconds spent in wait_tick (the mission's lockstep compute time leaves it out)
        self.waited_s = 0.0
        self._held: list[protocol.Message] = []  # decoded after a tick marker: the next call's
        self._tick_frames: bytes | None = None  # the last COMMAND batch sent, until its marker
        self._last_marker: int | None = None  # uptime_ms of the last tick marker
        self._reconfig: list[protocol.Message] = []  # re-sent after a reset, not yet acknowledged
        self._reconfig_due = 0.0
        self._reconfig_wait = CONFIG_RETRY_S

    @property
    def gateway_resets(self) -> int:
        return self.counters["gateway_resets"]

    @property
    def warming_up(self) -> bool:
        """v2: the next tick's COMMANDs still go out as COMMANDs (V1_WARMUP_TICKS), unsealed."""
        return self.schedule == "v2" and self._warmup > 0

    # -- handshake ---------------------------------------------------------------------------

    def _wait(self, seconds: float) -> list[protocol.Message]:
        self.clock.sleep_until(self.clock.now() + seconds)
        return self.decoder.feed(self.transport.read(self.read_timeout))

    def _check_ready(self, ready: protocol.Ready) -> None:
        ours = (protocol.PROTOCOL_VERSION, protocol.SCHEMA_HASH)
        theirs = (ready.protocol_version, ready.schema_hash)
        version = versions.supported(*theirs)
        if version is None or version.protocol_version != self.wire_version:
            raise IncompatibleGatewayError(ours, theirs)
        want = self.radio.schedule
        if self.seal is not None and want == "v1":
            # authentication exists only in schedule v2 (docs/security.md): a keyed robot refuses
            # every v1 COMMAND, so a keyed team is driven in v2 whatever the default schedule
            want = "v2"
        if want == "v2" and "v2" not in version.schedules:
            raise HandshakeError(
                f"{self.transport.url}: gateway.radio.schedule is v2, but the gateway speaks protocol "
                f"version {ready.protocol_version}, which has only the v1 schedule (use auto or v1, "
                f"or flash a gateway of version {protocol.PROTOCOL_VERSION})")
        self.schedule = "v2" if want != "v1" and "v2" in version.schedules else "v1"
        if ready.role != protocol.Role.GATEWAY:
            role = protocol.Role(ready.role).name.lower()
            raise HandshakeError(f"{self.transport.url}: the device says it is a {role}, not a gateway")
        if ready.max_robots and len(self.robots) > ready.max_robots:
            raise HandshakeError(f"{self.transport.url}: the gateway schedules at most {ready.max_robots} "
                                 f"robots, the configuration has {len(self.robots)}")

    def handshake(self, timeout_s: float = 5.0) -> protocol.Ready:
        """READY/HELLO, version check, CONFIG, all within ``timeout_s``; returns the gateway's READY."""
        self.transport.write(b"\x00")  # close any partial frame a previous session left
        if self.wire_version != protocol.PROTOCOL_VERSION:  # a new handshake starts in ours
            self.wire_version = protocol.PROTOCOL_VERSION
            self.decoder = protocol.FrameDecoder()
        hello = protocol.encode_frame(protocol.Hello(protocol_version=protocol.PROTOCOL_VERSION,
                                                     schema_hash=protocol.SCHEMA_HASH))
        deadline = self.clock.now() + timeout_s
        next_hello = self.clock.now()
        interval = HELLO_INTERVAL_S
        sent = 0
        ready: protocol.Ready | None = None
        refusal: protocol.Error | None = None
        while ready is None:
            now = self.clock.now()
            if now >= deadline:
                if self.decoder.foreign_ready is not None:
                    raise IncompatibleGatewayError((protocol.PROTOCOL_VERSION, protocol.SCHEMA_HASH),
                                                   self.decoder.foreign_ready)
                if refusal is not None:
                    raise HandshakeError(
                        f"{self.transport.url}: the gateway refused this host's schema "
                        f"0x{protocol.SCHEMA_HASH:08X} (its own hash ends in 0x{refusal.detail:04X}) "
                        f"and no READY came within {timeout_s:g} s")
                got = self.decoder.counters["frames"] + self.decoder.errors
                raise NoGatewayError(
                    f"{self.transport.url}: no READY from a gateway within {timeout_s:g} s "
                    f"({sent} HELLO sent, {self.transport.bytes_read} bytes, {got} frames received): "
                    f"is the gateway flashed, powered and on this port, at this baud rate?")
            if now >= next_hello:
                self.transport.write(hello)
                self.counters["hellos_sent"] += 1
                if sent:
                    self.counters["hello_retries"] += 1
                sent += 1
                next_hello = now + interval
                interval = min(2 * interval, HELLO_INTERVAL_MAX_S)
            for msg in self._wait(POLL_STEP_S):
                if isinstance(msg, protocol.Ready):
                    ready = msg
                elif (isinstance(msg, protocol.Error) and msg.code == protocol.ErrorCode.SCHEMA_MISMATCH
                      and msg.ref_id == protocol.Hello.MSG_ID):
                    # protocol/README.md, Handshake 2: it comes with a READY that holds the gateway's
                    # whole hash (detail is only its low 16 bits), which _check_ready then names
                    refusal = msg
            foreign = self.decoder.foreign_ready
            if ready is None and foreign is not None:
                legacy = versions.supported(*foreign)
                if legacy is None or legacy.protocol_version == self.wire_version:
                    raise IncompatibleGatewayError((protocol.PROTOCOL_VERSION, protocol.SCHEMA_HASH),
                                                   foreign)
                # a gateway of a version this host still serves: speak its version from here on
                self.wire_version = legacy.protocol_version
                self.decoder = protocol.FrameDecoder(version=legacy.protocol_version)
                hello = protocol.encode_frame(
                    protocol.Hello(protocol_version=legacy.protocol_version, schema_hash=legacy.schema_hash),
                    version=legacy.protocol_version)
                next_hello = now
        self._check_ready(ready)
        self.ready = ready
        self._configure_until(deadline, timeout_s)
        self._tick_frames = None  # a new session: no tick outstanding
        self._last_marker = None
        self._held.clear()
        self._warmup = self.v1_warmup_ticks
        return ready

    def configure(self, timeout_s: float = 1.0) -> None:
        """Send CONFIG and ROBOT_ADDRESS, each retried until ERROR(ok), all within ``timeout_s``."""
        self._configure_until(self.clock.now() + timeout_s, timeout_s)

    def _configure_until(self, deadline: float, timeout_s: float) -> None:
        for msg in self.radio.config_messages(self.robots):
            frame = protocol.encode_frame(msg, self.wire_version)
            wait = CONFIG_RETRY_S
            tries = 0
            while True:
                if self.clock.now() >= deadline:
                    raise HandshakeError(f"{self.transport.url}: no answer to {msg.NAME} within the "
                                         f"handshake's {timeout_s:g} s ({tries} sent)")
                self.transport.write(frame)
                self.counters["config_sent"] += 1
                if tries:
                    self.counters["config_retries"] += 1
                tries += 1
                if self._await_ok(msg, min(self.clock.now() + wait, deadline)):
                    break
                wait = min(2 * wait, CONFIG_RETRY_MAX_S)

    def _await_ok(self, msg: protocol.Message, until: float) -> bool:
        """Poll until ERROR(ok) answers ``msg`` (True) or ``until`` passes (False); a refusal raises."""
        while self.clock.now() < until:
            for ans in self._wait(POLL_STEP_S):
                if not isinstance(ans, protocol.Error) or not _answers(ans, msg):
                    continue
                if ans.code != protocol.ErrorCode.OK:
                    raise HandshakeError(f"{self.transport.url}: the gateway refused {msg.NAME}: "
                                         f"{protocol.ErrorCode(ans.code).name.lower()} "
                                         f"(detail {ans.detail})")
                return True
        return False

    # -- traffic -----------------------------------------------------------------------------

    def send(self, messages: Iterable[protocol.Message]) -> None:
        """Encode and write ``messages`` in one write.

        A write that holds COMMANDs is a lockstep tick: :meth:`wait_tick` waits for its
        marker and resends exactly these bytes if the line loses some of them.
        """
        msgs = list(messages)
        version = self.wire_version
        if self.schedule == "v2":
            commands = [m for m in msgs if isinstance(m, protocol.Command)]
            if commands and self._warmup > 0:
                self._warmup -= 1  # V1_WARMUP_TICKS: these go out as COMMANDs, below
                commands = []
            if commands:
                frames = [protocol.encode_frame(m, version) for m in msgs
                          if not isinstance(m, protocol.Command)]
                batches = batch_frames(commands, self.seal, version)
                self.counters["batches_sent"] += len(batches)
                data = b"".join(frames + batches)
                self.transport.write(data)
                self._tick_frames = data
                return
        data = b"".join(protocol.encode_frame(m, version) for m in msgs)
        self.transport.write(data)
        if any(isinstance(m, protocol.Command) for m in msgs):
            self._tick_frames = data

    def estop(self, reason: int = 0) -> None:
        data = protocol.encode_frame(protocol.Estop(reason=reason), self.wire_version)
        if self.schedule == "v2" and self.seal is not None:
            # authenticated robots obey only a sealed ESTOP unit (docs/security.md, ESTOP policy):
            # one per robot after the gateway's own ESTOP (which legacy robots still obey)
            stops = [protocol.Command(robot=r, seq=0, duty_left=0, duty_right=0,
                                      flags=int(protocol.CommandFlags.ESTOP), expiry_ms=1000)
                     for r in self.robots]
            data += b"".join(batch_frames(stops, self.seal, self.wire_version))
        self.transport.write(data)

    def poll(self) -> list[protocol.Message]:
        """Messages received since the last poll; handles a gateway reset transparently."""
        out = self._held
        self._held = []
        out += self._handle(self.decoder.feed(self.transport.read(0.0)))
        self._retry_reconfig()
        return out

    def wait_tick(self, timeout_s: float) -> list[protocol.Message]:
        """Lockstep over a stream: the messages up to and including the last tick's LINK_STATS.

        The tick is the last :meth:`send` that held COMMANDs; with none outstanding (the
        first tick, or right after a handshake) this is :meth:`poll`.  Whatever arrived after
        the marker is kept for the next call.  After TICK_RESEND_QUIET_READS reads in a row
        without a byte (TICK_RESEND_QUIET_READS_FIRMWARE for a gateway whose READY does not say
        ``emulated``; one, when a damaged frame or a NACK came meanwhile) the tick's COMMANDs are
        written again (the gateway ignores the copies it has and re-sends the marker of a tick
        it has run: protocol/README.md).
        READY, re-configuration and NACKs are handled as in :meth:`poll`.

        Resends into a silence back off (40 ms, 80, 160, ... then every 1 s).  Raises
        LinkLostError after ``timeout_s`` of silence -- counted as empty reads of
        TICK_READ_STEP_S each, so a host that is itself descheduled meanwhile does not give up
        on bytes that are waiting for it -- or, in process (reads that never wait), after
        TICK_MAX_RESENDS resends.
        """
        out = self.poll()
        frames = self._tick_frames
        if frames is None:
            return out
        started = time.perf_counter()
        emulated = self.ready is not None and self.ready.capabilities & protocol.Capabilities.EMULATED
        resend_after = TICK_RESEND_QUIET_READS if emulated else TICK_RESEND_QUIET_READS_FIRMWARE
        step = min(self.read_timeout, TICK_READ_STEP_S)
        try:
            cut = self._marker(out)
            quiet = silent_reads = resends = total = 0
            errors, nacks = self.decoder.errors, len(self.nacks)
            while cut is None:
                data = self.transport.read(step)
                if data:
                    quiet = silent_reads = resends = 0
                    n = len(out)
                    out += self._handle(self.decoder.feed(data))
                    cut = self._marker(out, n)
                    if self.decoder.errors != errors or len(self.nacks) != nacks:
                        # a damaged frame either way (or the gateway's NACK of one): once the
                        # line is quiet, resend at once rather than after the full silence
                        errors, nacks = self.decoder.errors, len(self.nacks)
                        quiet = resend_after - 1
                    if time.perf_counter() - started > 10 * timeout_s:  # bytes, but never a marker
                        self._give_up(out, f"{time.perf_counter() - started:.1f} s of bytes without "
                                           f"its LINK_STATS")
                    continue
                self._retry_reconfig()
                quiet += 1
                silent_reads += 1
                if silent_reads * step >= timeout_s or (step <= 0 and total >= TICK_MAX_RESENDS):
                    self._give_up(out, f"{silent_reads * step:.1f} s without a byte, "
                                       f"{total} resend(s) of the tick's commands")
                # a long silence is resent into ever more slowly: 40 ms, 80, 160, ... then every 1 s
                if quiet >= min(resend_after << min(resends, 8), TICK_RESEND_QUIET_READS_FIRMWARE):
                    quiet = 0
                    resends += 1
                    total += 1
                    self.counters["tick_resends"] += 1
                    self.transport.write(frames)
        finally:
            self.waited_s += time.perf_counter() - started
        self._held = out[cut + 1:]
        self._tick_frames = None
        return out[: cut + 1]

    def _give_up(self, received: list[protocol.Message], why: str) -> None:
        self._held = received  # what did arrive is still delivered, by the next poll
        raise LinkLostError(f"{self.transport.url}: the lockstep gateway did not finish its tick: {why}")

    def _marker(self, msgs: list[protocol.Message], start: int = 0) -> int | None:
        """Index of the first new tick marker in ``msgs[start:]``; stale markers are dropped."""
        i = start
        while i < len(msgs):
            m = msgs[i]
            if isinstance(m, protocol.LinkStats):
                if m.uptime_ms == self._last_marker:
                    self.counters["stale_markers"] += 1
                    del msgs[i]
                    continue
                self._last_marker = m.uptime_ms
                return i
            i += 1
        return None

    def _handle(self, msgs: list[protocol.Message]) -> list[protocol.Message]:
        out: list[protocol.Message] = []
        for m in msgs:
            if isinstance(m, protocol.Ready):
                self.counters["gateway_resets"] += 1
                self._check_ready(m)
                self.ready = m
                self._warmup = self.v1_warmup_ticks  # its robots may hold another session's seqs
                self._reconfig = self.radio.config_messages(self.robots)  # the gateway lost its CONFIG
                self.send(self._reconfig)
                self.counters["config_sent"] += len(self._reconfig)
                self._reconfig_wait = CONFIG_RETRY_S
                self._reconfig_due = self.clock.now() + self._reconfig_wait
                continue
            if isinstance(m, protocol.messages.TelemetryV2):
                if self.open_uplink is not None and not self.open_uplink(m.robot, m.pack()):
                    self.counters["uplinks_refused"] += 1
                    continue
                out.append(protocol.Telemetry(*(getattr(m, f) for f in _TELEMETRY_FIELDS)))
                continue
            if isinstance(m, protocol.Error):
                if self._reconfig and m.code == protocol.ErrorCode.OK:
                    self._reconfig = [c for c in self._reconfig if not _answers(m, c)]
                if m.code != protocol.ErrorCode.OK:
                    self.nacks.append(m)
            out.append(m)
        return out

    def _retry_reconfig(self) -> None:
        """Re-send the part of a post-reset configuration the gateway has not acknowledged."""
        if not self._reconfig or self.clock.now() < self._reconfig_due:
            return
        self.send(self._reconfig)
        self.counters["config_sent"] += len(self._reconfig)
        self.counters["config_retries"] += len(self._reconfig)
        self._reconfig_wait = min(2 * self._reconfig_wait, CONFIG_RETRY_MAX_S)
        self._reconfig_due = self.clock.now() + self._reconfig_wait
