"""The gateway emulator: the host's serial peer, the radio schedule and the robot team.

The emulator *is* the gateway.  It consumes the host's bytes exactly as the firmware
will (``protocol.FrameDecoder``: bounded, resynchronising, every bad frame counted, never
an exception) and answers on the same stream.

Serial behaviour
----------------
* **READY** at start (:meth:`Gateway.announce`, also called by the endpoints whenever a
  client connects) and in answer to every good HELLO: role ``gateway``, capabilities
  ``radio | emulated`` (+ ``pose_source`` when the scenario sends POSE), max_robots 32.
* **HELLO** with another ``protocol_version`` is refused with
  ERROR(version_mismatch, ref_id=0x01, detail=our protocol version); with another
  ``schema_hash`` with ERROR(schema_mismatch, ref_id=0x01, detail=low 16 bits of our
  hash).  While the last HELLO was refused, COMMAND and CONFIG are dropped (counted,
  answered with the same ERROR code); ESTOP is always obeyed.
* **CONFIG** sets the tick, retries, retry delay, data rate and the team (robot_mask);
  answered with ERROR(ok, ref_id=0x40).  **ROBOT_ADDRESS** is stored and answered with
  ERROR(ok, ref_id=0x41, detail=robot).  Before any CONFIG the team is every robot of the
  scenario (addresses = the scenario's robot ids) and the tick is the scenario's.
* **COMMAND**: the newest per robot is held and sent once per tick over the radio, never
  once its expiry_ms has passed since the gateway received it (the body is relayed
  unchanged, the robot counts its own expiry from its reception).  A COMMAND for a robot
  outside the team gets ERROR(unknown_robot, ref_id=0x10, ref_seq=seq, detail=robot).
* **ESTOP** drops every held command and sends an ESTOP body to every team robot, again
  each tick until that robot's radio acknowledges it or a new COMMAND for it arrives.
* Bad frames are counted by kind (the decoder's counters) and, for the kinds that mean a
  host bug rather than line noise, answered with ERROR: version -> version_mismatch,
  unknown_id -> unknown_message (ref_id = the id), bad_length -> bad_length (ref_id = the
  id, detail = the length), range -> out_of_range (ref_id = the id); crc -> bad_crc.  At
  most ``max_error_replies`` ERRORs per tick; the rest are counted in
  ``errors_suppressed``.  cobs/oversize/truncated frames are only counted.
* Messages the host has no business sending (READY, TELEMETRY, POSE, LINK_STATS, ERROR)
  are counted in ``unexpected`` and ignored.

Each tick (``tick_us``, default 10 ms)
--------------------------------------
1. The radio serves the team's robots in address order (rotating the start when the tick
   overflows): one exchange (:mod:`sim_robot.radio`) per robot that has a body to send.
   An exchange starts only if one attempt still fits in the tick, and retries stop at
   the tick's end, so a 10 ms tick at 2 Mbps carries about 14–17 clean exchanges; the
   robots that did not fit are served first in the next tick.
2. Every robot advances to the tick's end; a delivered body reaches its firmware at the
   modelled arrival time (:mod:`sim_robot.world`).
3. The gateway writes, in this order: one TELEMETRY per acknowledged exchange (its ACK
   payload, relayed with the robot address in front: one exchange old), one POSE per team
   robot measured at the tick's end, and one LINK_STATS (round-robin over the team).

LINK_STATS serial counters: ``serial_crc_errors`` = crc; ``serial_framing_errors`` = cobs +
oversize + truncated + bad_length + range; ``serial_unknown`` = unknown_id + version;
``serial_overruns`` = bytes dropped because the host did not read (``out_limit``).

Clocks (who advances time) -- see :mod:`sim_robot.endpoints` for the endpoints:

``explicit``  time moves only through :meth:`Gateway.advance` / :meth:`Gateway.tick`
              (the in-process endpoint's ``advance(dt)``, the real-time server loop).
``host``      lockstep driven by the host's frames (protocol/README.md, "Lockstep over a
              stream", is the specification): a tick runs as soon as the COMMANDs received
              since the last tick (one "batch") cover the robots of the previous batch (at
              first, and after a HELLO or CONFIG: every team robot).  A COMMAND whose seq
              equals the last one accepted for that robot is a copy (a resend, or a frame
              the line doubled): it is counted in ``duplicate_commands`` and changes
              nothing, except that once copies of every command the last tick consumed
              have arrived, that tick's LINK_STATS (the tick marker) is written again
              (``markers_resent``), so a host whose marker was lost learns the tick ran.
              A new COMMAND for a robot already in the batch first runs the tick for the
              batch so far and makes that smaller set the new expectation, so a host that
              stops commanding a robot (e.g. one excluded after a severe fault) loses one
              tick, not the lockstep; a robot that comes back joins the next batch.  An
              ESTOP runs a tick at once.  A host that wants time to pass without driving
              sends COMMANDs without the enable flag.  A good HELLO starts a new host
              session: the batch, the expectation and the copies' memory are cleared.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

from protocol import (
    PROTOCOL_VERSION,
    SCHEMA_HASH,
    Capabilities,
    Command,
    Config,
    Error,
    ErrorCode,
    Estop,
    FrameDecoder,
    Hello,
    LinkStats,
    Pose,
    Ready,
    RobotAddress,
    Role,
    Telemetry,
    encode_frame,
)
from protocol.errors import (
    CrcError,
    LengthError,
    ProtocolError,
    UnknownMessageError,
    ValidationError,
    VersionMismatchError,
)
from protocol.framing import build_frames
from protocol.messages import MESSAGE_CLASSES
from sim_robot.errors import ParameterError
from sim_robot.faults import FaultSchedule
from sim_robot.radio import SETTLE_US, TURNAROUND_US, LinkParams, air_time_us
from sim_robot.world import RobotSpec, SimRobot

PROCESSING_US = 100  # the gateway MCU's share of each exchange (ghost robots)
TickPolicy = Literal["explicit", "host"]
TICK_POLICIES: tuple[str, ...] = ("explicit", "host")
MAX_ROBOTS = 32  # the address space of COMMAND.robot (0..31)
_ID_BY_NAME = {c.NAME: c.MSG_ID for c in MESSAGE_CLASSES}
_TELEMETRY_ID = Telemetry.MSG_ID
_READY_ID = Ready.MSG_ID
_POSE_ID = Pose.MSG_ID
_POSE_PACK = Pose.STRUCT.pack
_LINK_STATS_PACK = LinkStats.STRUCT.pack
_ESTOP_BODY = Estop(reason=0).pack_radio()


@dataclass
class RadioSettings:
    """What CONFIG sets (defaults from the scenario until the host sends one)."""

    channel: int = 76
    data_rate: int = 1
    tick_us: int = 10000
    retries: int = 3
    retry_delay: int = 1
    robot_mask: int = 0
    address_base: bytes = b"\xe7\xe7\xe7\xe7"
    addresses: dict[int, bytes] = field(default_factory=dict)


class _Held(NamedTuple):
    body: bytes
    seq: int
    deadline_us: int  # the gateway stops sending at this time


_new_held = tuple.__new__  # _Held from a tuple without the NamedTuple's Python-level __new__


class _GhostLink:
    """A team address with no robot behind it: every attempt fails."""

    def __init__(self) -> None:
        self.sent = self.acked = self.retries_total = self.lost = 0
        self.signal_ok = 0


class Gateway:
    """The gateway and its team, with no transport: bytes in (:meth:`receive`), bytes out (:meth:`read`)."""

    def __init__(
        self,
        robots: Sequence[RobotSpec],
        faults: FaultSchedule | None = None,
        seed: int = 0,
        *,
        tick_us: int = 10000,
        policy: TickPolicy = "explicit",
        build_id: int = 0,
        send_pose: bool = True,
        max_error_replies: int = 8,
        out_limit: int = 1 << 20,
    ) -> None:
        if policy not in TICK_POLICIES:
            raise ParameterError(f"tick policy must be one of {TICK_POLICIES}, got {policy!r}")
        if not 1000 <= tick_us <= 60000:
            raise ParameterError(f"tick_us must lie in 1000..60000, got {tick_us!r}")
        addresses = [r.address for r in robots]
        if len(set(addresses)) != len(addresses):
            raise ParameterError(f"robot addresses must be unique, got {addresses}")
        if any(not 0 <= a < MAX_ROBOTS for a in addresses):
            raise ParameterError(f"robot addresses must lie in 0..{MAX_ROBOTS - 1}, got {addresses}")
        self.policy: TickPolicy = policy
        self.build_id = build_id
        self.send_pose = send_pose
        self.max_error_replies = max_error_replies
        self.out_limit = out_limit
        self.seed = seed
        schedule = faults if faults is not None else FaultSchedule()
        self.robots: dict[int, SimRobot] = {
            r.address: SimRobot(r, schedule, seed) for r in sorted(robots, key=lambda r: r.address)
        }
        first = robots[0].link if robots else LinkParams()
        self.settings = RadioSettings(
            tick_us=tick_us,
            retries=first.retries,
            retry_delay=first.retry_delay,
            data_rate=first.data_rate,
            robot_mask=sum(1 << a for a in addresses),
        )
        self.now_us = 0
        self._target_us = 0
        self.decoder = FrameDecoder()
        self._out = bytearray()
        self._held: dict[int, _Held] = {}
        self._estop_pending: set[int] = set()
        self._ghosts: dict[int, _GhostLink] = {}
        self._batch: set[int] = set()
        self._expected: frozenset[int] | None = None  # robots of the last batch (None: the whole team)
        self._last_seq: dict[int, int] = {}  # host policy: robot -> seq of its last accepted COMMAND
        self._consumed: frozenset[int] = frozenset()  # host policy: the batch the last tick ran
        self._resent: set[int] = set()  # host policy: consumed robots whose copy came since
        self._marker_payload = b""  # host policy: the last tick's LINK_STATS payload
        self._refused: ErrorCode | None = None
        self._rr_radio = 0
        self._rr_stats = 0
        self._error_budget = max_error_replies
        self._attempt_cache: dict[tuple[int, int, int, int], int] = {}
        self._team_mask = -1
        self._team: list[int] = []
        self._team_set: frozenset[int] = frozenset()
        self.robot_ready: dict[int, bool] = dict.fromkeys(self.robots, False)
        self.counters: dict[str, int] = dict.fromkeys(
            (
                "ticks",
                "commands",
                "commands_refused",
                "unknown_robot",
                "unexpected",
                "hellos",
                "hellos_refused",
                "configs",
                "estops",
                "error_replies",
                "errors_suppressed",
                "tx_dropped",
                "exchanges_skipped",
                "telemetry_relayed",
                "duplicate_commands",
                "markers_resent",
            ),
            0,
        )
        self.announce()

    # -- host -> gateway ----------------------------------------------------------------------
    def receive(self, data: bytes | bytearray | memoryview) -> None:
        """Consume bytes from the host (any chunking).  Never raises for bad input."""
        data = bytes(data)
        dec = self.decoder
        start, n = 0, len(data)
        while start < n:  # frame by frame, so each bad frame gets its own reply
            end = data.find(b"\x00", start)
            stop = n if end < 0 else end + 1
            before = dec.last_error  # the decoder makes a new error object for each bad frame
            messages = dec.feed(data[start:stop])
            if dec.last_error is not before:
                self._on_bad_frame(dec.last_error)
            for msg in messages:
                if type(msg) is Command:  # the common frame, without the dispatch call
                    self._on_command(msg)
                else:
                    self._dispatch(msg)
            start = stop

    def _dispatch(self, msg: object) -> None:
        if isinstance(msg, Command):
            self._on_command(msg)
        elif isinstance(msg, Hello):
            self._on_hello(msg)
        elif isinstance(msg, Estop):
            self._on_estop()
        elif isinstance(msg, Config):
            self._on_config(msg)
        elif isinstance(msg, RobotAddress):
            self._on_robot_address(msg)
        else:
            self.counters["unexpected"] += 1

    def _on_hello(self, msg: Hello) -> None:
        self.counters["hellos"] += 1
        if msg.protocol_version != PROTOCOL_VERSION:
            self._refused = ErrorCode.VERSION_MISMATCH
            self.counters["hellos_refused"] += 1
            self._reply_error(ErrorCode.VERSION_MISMATCH, Hello.MSG_ID, 0, PROTOCOL_VERSION, force=True)
        elif msg.schema_hash != SCHEMA_HASH:
            self._refused = ErrorCode.SCHEMA_MISMATCH
            self.counters["hellos_refused"] += 1
            self._reply_error(ErrorCode.SCHEMA_MISMATCH, Hello.MSG_ID, 0, SCHEMA_HASH & 0xFFFF, force=True)
        else:
            self._refused = None
            if self.policy == "host":  # a new host session: forget the last one's lockstep state
                self._batch.clear()
                self._expected = None
                self._last_seq.clear()
                self._consumed = frozenset()
                self._resent.clear()
            self.announce()

    def _on_command(self, cmd: Command) -> None:
        if self._refused is not None:
            self.counters["commands_refused"] += 1
            self._reply_error(self._refused, Command.MSG_ID, cmd.seq, cmd.robot)
            return
        if not (self.settings.robot_mask >> cmd.robot) & 1:
            self.counters["unknown_robot"] += 1
            self._reply_error(ErrorCode.UNKNOWN_ROBOT, Command.MSG_ID, cmd.seq, cmd.robot)
            return
        if self.policy == "host":
            if self._last_seq.get(cmd.robot) == cmd.seq:
                self._on_copy(cmd.robot)
                return
            self._last_seq[cmd.robot] = cmd.seq
        self.counters["commands"] += 1
        if self.policy == "host" and cmd.robot in self._batch:
            self._expected = frozenset(self._batch)  # the host has dropped the missing robots
            self.tick()
        self._held[cmd.robot] = _new_held(
            _Held, (cmd.pack_radio(), cmd.seq, self.now_us + cmd.expiry_ms * 1000)
        )
        self._estop_pending.discard(cmd.robot)
        if self.policy == "host":
            self._batch.add(cmd.robot)
            expected = self._expected if self._expected is not None else self._team_frozen()
            if self._batch.issuperset(expected):
                self._expected = frozenset(self._batch)
                self.tick()

    def _on_copy(self, robot: int) -> None:
        """A copy of the last COMMAND accepted for ``robot`` (host policy): see the module docstring."""
        self.counters["duplicate_commands"] += 1
        if robot in self._batch or robot not in self._consumed:
            return  # the batch in progress already has it
        self._resent.add(robot)
        if self._resent.issuperset(self._consumed):
            self._resent.clear()
            self.counters["markers_resent"] += 1
            self._write(build_frames(PROTOCOL_VERSION, [(LinkStats.MSG_ID, self._marker_payload)]))

    def _on_estop(self) -> None:
        self.counters["estops"] += 1
        self._held.clear()
        self._estop_pending = set(self.team())
        if self.policy == "host":
            self.tick()

    def _on_config(self, msg: Config) -> None:
        if self._refused is not None:
            self._reply_error(self._refused, Config.MSG_ID, 0, 0)
            return
        self.counters["configs"] += 1
        s = self.settings
        s.channel, s.data_rate, s.tick_us = msg.channel, msg.data_rate, msg.tick_us
        s.retries, s.retry_delay, s.robot_mask, s.address_base = (
            msg.retries,
            msg.retry_delay,
            msg.robot_mask,
            msg.address_base,
        )
        team = set(self.team())
        for robot in list(self._held):
            if robot not in team:
                del self._held[robot]
        self._batch &= team
        self._expected = None
        self._reply_error(ErrorCode.OK, Config.MSG_ID, 0, 0, force=True)

    def _on_robot_address(self, msg: RobotAddress) -> None:
        self.settings.addresses[msg.robot] = msg.address
        self._reply_error(ErrorCode.OK, RobotAddress.MSG_ID, 0, msg.robot, force=True)

    def _on_bad_frame(self, exc: ProtocolError | None) -> None:
        if isinstance(exc, VersionMismatchError):
            self._reply_error(ErrorCode.VERSION_MISMATCH, 0, 0, PROTOCOL_VERSION)
        elif isinstance(exc, UnknownMessageError):
            self._reply_error(ErrorCode.UNKNOWN_MESSAGE, exc.msg_id & 0xFF, 0, 0)
        elif isinstance(exc, LengthError):
            self._reply_error(
                ErrorCode.BAD_LENGTH, _ID_BY_NAME.get(str(exc.args[0]).split(":")[0], 0), 0, exc.got & 0xFFFF
            )
        elif isinstance(exc, ValidationError):
            self._reply_error(ErrorCode.OUT_OF_RANGE, _ID_BY_NAME.get(exc.message_name, 0), 0, 0)
        elif isinstance(exc, CrcError):
            self._reply_error(ErrorCode.BAD_CRC, 0, 0, 0)

    def _reply_error(
        self, code: ErrorCode, ref_id: int, ref_seq: int, detail: int, force: bool = False
    ) -> None:
        if not force:
            if self._error_budget <= 0:
                self.counters["errors_suppressed"] += 1
                return
            self._error_budget -= 1
        self.counters["error_replies"] += 1
        self._write(encode_frame(Error(code=int(code), ref_id=ref_id, ref_seq=ref_seq, detail=detail)))

    # -- gateway -> host ----------------------------------------------------------------------
    def announce(self) -> None:
        """Queue a READY (at start, on a new client, in answer to HELLO)."""
        caps = Capabilities.RADIO | Capabilities.EMULATED
        if self.send_pose:
            caps |= Capabilities.POSE_SOURCE
        self._write(
            encode_frame(
                Ready(
                    protocol_version=PROTOCOL_VERSION,
                    schema_hash=SCHEMA_HASH,
                    build_id=self.build_id,
                    role=int(Role.GATEWAY),
                    capabilities=int(caps),
                    max_robots=MAX_ROBOTS,
                )
            )
        )

    def _write(self, frame: bytes) -> None:
        if len(self._out) + len(frame) > self.out_limit:
            self.counters["tx_dropped"] += len(frame)
            return
        self._out += frame

    def read(self, size: int = -1) -> bytes:
        """Take up to ``size`` (all if negative) queued bytes for the host."""
        if size < 0 or size >= len(self._out):
            out = bytes(self._out)
            self._out.clear()
            return out
        out = bytes(self._out[:size])
        del self._out[:size]
        return out

    @property
    def pending_output(self) -> int:
        return len(self._out)

    # -- time -----------------------------------------------------------------------------------
    def team(self) -> list[int]:
        """The addresses in the team (robot_mask), ascending."""
        mask = self.settings.robot_mask
        if mask != self._team_mask:
            self._team = [a for a in range(MAX_ROBOTS) if (mask >> a) & 1]
            self._team_set = frozenset(self._team)
            self._team_mask = mask
        return list(self._team)

    def _team_frozen(self) -> frozenset[int]:
        if self.settings.robot_mask != self._team_mask:
            self.team()
        return self._team_set

    def advance(self, dt: float) -> int:
        """Advance simulated time by dt seconds, running every tick that completes; returns ticks run.

        Time that does not fill a whole tick is carried to the next call.
        """
        if not dt >= 0:
            raise ParameterError(f"advance: dt must be >= 0, got {dt!r}")
        return self.advance_to(self._target_us + round(dt * 1e6))

    def advance_to(self, t_us: int) -> int:
        """Run the ticks that complete by simulated time t_us (µs since start)."""
        self._target_us = max(self._target_us, t_us)
        ran = 0
        while self.now_us + self.settings.tick_us <= self._target_us:
            self.tick()
            ran += 1
        return ran

    def _attempt_us(self, body_len: int, ack_len: int) -> int:
        """Radio time of one full attempt (the most a failed one takes), incl. processing."""
        s = self.settings
        key = (body_len, ack_len, s.data_rate, s.retry_delay)
        cached = self._attempt_cache.get(key)
        if cached is None:
            pkt = air_time_us(body_len, s.data_rate)
            ack = air_time_us(ack_len, s.data_rate)
            wait = max((s.retry_delay + 1) * 250, TURNAROUND_US + ack)
            cached = self._attempt_cache[key] = PROCESSING_US + SETTLE_US + pkt + wait
        return cached

    def _ghost_exchange(self, body_len: int, budget_us: int) -> tuple[int, int]:
        """(radio time, attempts) of an exchange nobody answers: every retry, within the budget."""
        s = self.settings
        per = self._attempt_us(body_len, 1) - PROCESSING_US
        tries = max(1, min(s.retries + 1, (budget_us - PROCESSING_US) // per))
        return PROCESSING_US + tries * per, tries

    def tick(self) -> None:
        """Run one radio tick: exchanges, physics to the tick's end, then the tick's output."""
        s = self.settings
        t0 = self.now_us
        T = s.tick_us
        t1 = t0 + T
        if s.robot_mask != self._team_mask:
            self.team()
        team = self._team
        if self.policy == "host":
            self._consumed = frozenset(self._batch)
            self._resent.clear()
        self._batch.clear()
        self._error_budget = self.max_error_replies
        k = self._rr_radio % len(team) if team else 0
        order = team[k:] + team[:k]
        offset = 0
        first_skipped: int | None = None
        deliveries: dict[int, tuple[int, bytes]] = {}
        acks: list[tuple[int, bytes]] = []
        robots = self.robots
        attempt_cache = self._attempt_cache
        rate, delay = s.data_rate, s.retry_delay
        held_bodies = self._held
        estop_pending = self._estop_pending
        for addr in order:
            robot = robots.get(addr)
            if robot is None:
                self._ghosts.setdefault(addr, _GhostLink())
            elif robot.link.params.burst is not None:
                robot.link.advance_channel(T)
            body = _ESTOP_BODY if addr in estop_pending else None
            if body is None:
                held = held_bodies.get(addr)
                if held is not None:
                    if t0 < held.deadline_us:
                        body = held.body
                    else:
                        del held_bodies[addr]
            if body is None:
                continue
            ack_payload = robot.firmware.ack_payload if robot is not None else b""
            attempt = attempt_cache.get((len(body), len(ack_payload) or 1, rate, delay))
            if attempt is None:
                attempt = self._attempt_us(len(body), max(len(ack_payload), 1))
            if offset + attempt > T:
                self.counters["exchanges_skipped"] += 1
                if first_skipped is None:
                    first_skipped = team.index(addr)
                continue
            if robot is None:
                ghost = self._ghosts[addr]
                ghost.sent += 1
                ghost.lost += 1
                used, tries = self._ghost_exchange(len(body), T - offset)
                ghost.retries_total += tries - 1
                offset += used
                continue
            _, delivered, arrival_us, acked, duration_us = robot.link.exchange(
                len(body), len(ack_payload), s.retries, delay, rate, budget_us=T - offset
            )
            if delivered:
                deliveries[addr] = (t0 + offset + arrival_us, body)
            if acked:
                acks.append((addr, ack_payload))
                if body is _ESTOP_BODY:
                    estop_pending.discard(addr)
            offset += duration_us
        self._rr_radio = first_skipped if first_skipped is not None else 0
        for addr, robot in robots.items():
            arrival = deliveries.get(addr)
            if arrival is None:
                robot.advance(t0, t1)
            else:
                robot.advance(t0, t1, arrival[0], arrival[1])
        self.now_us = t1
        self._target_us = max(self._target_us, t1)
        self.counters["ticks"] += 1
        self._emit(acks, team, t1)

    def _emit(self, acks: Iterable[tuple[int, bytes]], team: list[int], t_us: int) -> None:
        frames: list[tuple[int, bytes]] = []  # (msg_id, payload)
        append = frames.append
        relayed = 0
        for addr, payload in acks:
            if payload and payload[0] == _TELEMETRY_ID:
                relayed += 1
                append((_TELEMETRY_ID, bytes((addr,)) + payload[1:]))
            elif payload and payload[0] == _READY_ID:
                self.robot_ready[addr] = True
        if relayed:
            self.counters["telemetry_relayed"] += relayed
        ms = (t_us // 1000) & 0xFFFF
        if self.send_pose:
            robots = self.robots
            for addr in team:
                robot = robots.get(addr)
                if robot is not None and robot.pose_enabled:
                    append((_POSE_ID, _POSE_PACK(addr, ms, *robot.pose_raw())))
        if team:
            addr = team[self._rr_stats % len(team)]
            self._rr_stats = (self._rr_stats + 1) % len(team)
            payload = _LINK_STATS_PACK(*self._link_stats_fields(addr))
            self._marker_payload = payload
            append((LinkStats.MSG_ID, payload))
        self._write(build_frames(PROTOCOL_VERSION, frames))

    def _link_stats_fields(self, addr: int) -> tuple[int, ...]:
        robot = self.robots.get(addr)
        link = robot.link if robot is not None else self._ghosts.get(addr, _GhostLink())
        c = self.decoder.counters
        m32, m16 = 0xFFFFFFFF, 0xFFFF
        return (
            addr,
            link.sent & m32,
            link.acked & m32,
            link.retries_total & m32,
            link.lost & m32,
            link.signal_ok,
            c["crc"] & m16,
            (c["cobs"] + c["oversize"] + c["truncated"] + c["bad_length"] + c["range"]) & m16,
            (c["unknown_id"] + c["version"]) & m16,
            self.counters["tx_dropped"] & m16,
            (self.now_us // 1000) & m32,
        )

    def link_stats(self, addr: int) -> LinkStats:
        """The LINK_STATS message for one team address now (what the tick emits, validated)."""
        return LinkStats(*self._link_stats_fields(addr))

    # -- observation ------------------------------------------------------------------------------
    def status_line(self) -> str:
        """One line for a live display: time, serial counters, each robot's link and pose."""
        dec = self.decoder
        parts = [
            f"t={self.now_us / 1e6:8.2f}s",
            f"rx={dec.counters['frames']}",
            f"bad={dec.errors}",
            f"cmd={self.counters['commands']}",
        ]
        for addr in self.team():
            robot = self.robots.get(addr)
            if robot is None:
                continue
            st = robot.state
            fw = robot.firmware
            flag = "E" if fw.estop else "F" if fw.failsafe else "D" if fw.driving else "-"
            loss = robot.link.lost / robot.link.sent if robot.link.sent else 0.0
            parts.append(f"r{addr}:{flag}({st.x:+.2f},{st.y:+.2f},{st.phi:+.2f}) loss={loss:.0%}")
        return " ".join(parts)
