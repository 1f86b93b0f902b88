"""The emulated gateway: the firmware's own gateway logic, run natively, with its team.

SITL, as ArduPilot and PX4 do it: the gateway's behaviour is ``firmware/src/logic/gateway.cpp``
(serial protocol, team table, radio schedule, LINK_STATS; documented in
``firmware/src/logic/gateway.h`` and protocol/README.md), compiled for this machine
(:mod:`sim_robot.native`).  This module supplies only the hardware around it:

* the **clock**: simulated µs; between ticks it stands at the start of the next tick period,
  and the radio advances it during a transaction;
* the **serial line**: the host's bytes in (:meth:`Gateway.receive`), the gateway's frames out
  (:meth:`Gateway.read`; at most ``out_limit`` bytes wait for the host, the rest are dropped and
  counted in ``tx_dropped``);
* the **radio**: each transaction the firmware starts is given to the robot listening on its
  address (``address_base`` then the robot's address byte: the firmware's build defaults,
  protocol/definition.yaml ``defaults:``) through that robot's channel model
  (:mod:`sim_robot.radio`: loss, bursts, timing); nobody listening means every attempt fails;
* the **world**: after the tick's radio work, every robot's physics advances to the tick's end
  and receives its bodies at their arrival times (:mod:`sim_robot.world`), running the robot's
  own firmware logic (:mod:`sim_robot.robot`);
* **POSE** (an emulator-only pose source, like a motion-capture system on the host's side): one
  per team robot measured at the tick's end, written just before the tick's LINK_STATS;
* **READY**: the firmware's own, with EMULATED (and POSE_SOURCE when the scenario sends POSE)
  among its capabilities; :meth:`Gateway.announce` repeats it for a new client.

Like the board, the emulated gateway boots with the shared defaults and an EMPTY team: a COMMAND
before the host's CONFIG is answered ERROR(not_configured), and nothing is sent per tick until a
CONFIG names the team.  The robots given to :class:`Gateway` are the ones within its radio's
reach (each listening on its own address), not its team.

Clocks (who advances time) -- see :mod:`sim_robot.endpoints` for the endpoints:

``explicit``  time moves only through :meth:`Gateway.advance` / :meth:`Gateway.tick`
              (the in-process endpoint's ``advance(dt)``, the real-time server loop).
``host``      lockstep driven by the host's frames (protocol/README.md, "Lockstep over a
              stream", is the specification): a tick runs as soon as the COMMANDs received
              since the last tick (one "batch") cover the robots of the previous batch (at
              first, and after a HELLO or CONFIG: every team robot).  A COMMAND whose seq
              equals the last one accepted for that robot is a copy (a resend, or a frame
              the line doubled): it is counted in ``duplicate_commands`` and runs no tick,
              except that once copies of every command the last tick consumed have
              arrived, that tick's LINK_STATS (the tick marker) is written again
              (``markers_resent``), so a host whose marker was lost learns the tick ran.
              A new COMMAND for a robot already in the batch first runs the tick for the
              batch so far and makes that smaller set the new expectation, so a host that
              stops commanding a robot (e.g. one excluded after a severe fault) loses one
              tick, not the lockstep; a robot that comes back joins the next batch.  An
              ESTOP runs a tick at once.  A host that wants time to pass without driving
              sends COMMANDs without the enable flag.  A HELLO starts a new host session:
              the batch, the expectation and the copies' memory are cleared.
              The lockstep sees the host's frames through the firmware's own decoder
              (a second instance over the same bytes), so it agrees with the gateway on
              every frame.

The gateway's counters (the firmware's and its decoder's) are :meth:`Gateway.firmware_counters`;
``counters`` holds the emulator's own (ticks run, frames seen by the lockstep, copies, markers).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Literal

import numpy as np

from protocol import (
    Capabilities,
    Command,
    Config,
    Estop,
    Hello,
    Pose,
    encode_frame,
)
from protocol.messages import (
    DEFAULT_ADDRESS_BASE,
    DEFAULT_CHANNEL,
    DEFAULT_DATA_RATE,
    DEFAULT_RETRIES,
    DEFAULT_RETRY_DELAY,
    DEFAULT_TICK_US,
    MAX_ROBOTS,
    CommandBatch,
)
from protocol.stream import COUNTER_NAMES
from sim_robot import team_kernel
from sim_robot.errors import ParameterError, SimRobotError
from sim_robot.faults import FaultSchedule
from sim_robot.native import NativeGateway, pack_exchange
from sim_robot.radio import LinkParams, RadioLink
from sim_robot.world import RobotSpec, SimRobot

if TYPE_CHECKING:
    from host.link.auth import RobotKey
    from sim_robot.security import RogueSpec

TickPolicy = Literal["explicit", "host"]
TICK_POLICIES: tuple[str, ...] = ("explicit", "host")
ADDRESS_SPACE = 32  # COMMAND.robot is 0..31
_COMMAND_ID = Command.MSG_ID
_HELLO_ID = Hello.MSG_ID
_ESTOP_ID = Estop.MSG_ID
_CONFIG_ID = Config.MSG_ID
_POSE_ID = Pose.MSG_ID
_BATCH_ID = CommandBatch.MSG_ID
_BATCH_FIRST = 0x01  # COMMAND_BATCH.batch_flags bit 0: the host tick's first batch
_POSE_PACK = Pose.STRUCT.pack
_POSE_SIZE = Pose.PAYLOAD_SIZE
#: the firmware's decoder counters, under the Python decoder's names (protocol.stream)
_DECODER_KEYS = ("frames", "cobs", "oversize", "truncated", "crc", "version", "unknown_id", "bad_length")


class DecoderView:
    """The gateway firmware's frame-decoder counters, shaped like protocol.FrameDecoder's."""

    def __init__(self, gateway: Gateway) -> None:
        self._gateway = gateway

    @property
    def counters(self) -> dict[str, int]:
        """Counts since the gateway booted (protocol.stream.COUNTER_NAMES)."""
        c = self._gateway.firmware_counters()
        out = {k: c[k] for k in _DECODER_KEYS}
        out["frames"] -= c["range_errors"]  # good messages: framed well and in range
        out["range"] = c["range_errors"]
        return {k: out[k] for k in COUNTER_NAMES}

    @property
    def errors(self) -> int:
        c = self.counters
        return sum(v for k, v in c.items() if k != "frames")


class SettingsView:
    """The settings in force (read from the firmware)."""

    def __init__(self, gateway: Gateway) -> None:
        self._gateway = gateway

    @property
    def tick_us(self) -> int:
        return self._gateway.tick_us


class Gateway:
    """The gateway and its team, with no transport: bytes in (:meth:`receive`), bytes out (:meth:`read`)."""

    def __init__(
        self,
        robots: Sequence[RobotSpec],
        faults: FaultSchedule | None = None,
        seed: int = 0,
        *,
        tick_us: int = DEFAULT_TICK_US,
        policy: TickPolicy = "explicit",
        send_pose: bool = True,
        out_limit: int = 1 << 20,
        keys: Mapping[int, RobotKey] | None = None,
        rogue: RogueSpec | None = None,
    ) -> None:
        if policy not in TICK_POLICIES:
            raise ParameterError(f"tick policy must be one of {TICK_POLICIES}, got {policy!r}")
        if tick_us != DEFAULT_TICK_US:
            raise ParameterError(
                f"tick_us {tick_us}: the emulated gateway runs the firmware, whose tick before CONFIG is "
                f"{DEFAULT_TICK_US} us (protocol/definition.yaml defaults); the host's CONFIG sets another"
            )
        addresses = [r.address for r in robots]
        if len(set(addresses)) != len(addresses):
            raise ParameterError(f"robot addresses must be unique, got {addresses}")
        if any(not 0 <= a < ADDRESS_SPACE for a in addresses):
            raise ParameterError(f"robot addresses must lie in 0..{ADDRESS_SPACE - 1}, got {addresses}")
        if len(addresses) > MAX_ROBOTS:
            raise ParameterError(f"a gateway schedules at most {MAX_ROBOTS} robots, got {len(addresses)}")
        self.policy: TickPolicy = policy
        self.send_pose = send_pose
        self.out_limit = out_limit
        self.seed = seed
        schedule = faults if faults is not None else FaultSchedule()
        self.robots: dict[int, SimRobot] = {
            r.address: SimRobot(r, schedule, seed) for r in sorted(robots, key=lambda r: r.address)
        }
        self._robot_list = list(self.robots.values())  # the radio's robot index
        self._links = [r.link for r in self._robot_list]
        self._bursty = [r.link for r in self._robot_list if r.link.params.burst is not None]
        # nobody listens on the address: every attempt fails (its own stream, unused by p = 1)
        self._ghost = RadioLink(LinkParams(loss=1.0), np.random.default_rng(0))
        self._callback_error: BaseException | None = None
        # the compiled world (channel model, robots, POSE in C; None: all in Python)
        self.world = team_kernel.team_kernel(self._robot_list)
        channel = self.world.channel_fn if self.world is not None else None
        caps = Capabilities.EMULATED | (Capabilities.POSE_SOURCE if send_pose else Capabilities(0))
        self.native = NativeGateway(self._channel if channel is None else channel, int(caps))  # type: ignore[arg-type]
        if self.world is not None:
            self.world.bind_gateway(self.native.deliveries, self.native.bodies)
        for robot in self._robot_list:
            self.native.attach(robot.firmware.native, DEFAULT_ADDRESS_BASE + bytes((robot.address,)))
        # issue 15: keyed robots and a rogue transmitter (sim_robot/security.py); None: neither
        self.security = None
        if keys or rogue:
            from sim_robot.security import EmulatorSecurity  # pyca cryptography: only when used

            self.security = EmulatorSecurity(self.robots, keys, rogue, seed)
        self.now_us = 0
        self._target_us = 0
        self._out = bytearray()
        self._ready_frame = self.native.begin(0)  # the firmware's READY at boot
        self.decoder = DecoderView(self)
        self.tick_us = self.native.tick_us()
        self._team: list[int] = self.native.team()
        self._team_set = frozenset(self._team)
        self._batch: set[int] = set()
        self._expected: frozenset[int] | None = None  # robots of the last batch (None: the whole team)
        self._last_seq: dict[int, int] = {}  # host policy: robot -> seq of its last accepted COMMAND
        self._consumed: frozenset[int] = frozenset()  # host policy: the batch the last tick ran
        self._resent: set[int] = set()  # host policy: consumed robots whose copy came since
        self._marker = b""  # the last tick's LINK_STATS frame
        self.settings = SettingsView(self)
        self.counters: dict[str, int] = dict.fromkeys(
            (
                "ticks",
                "commands",
                "unknown_robot",
                "hellos",
                "configs",
                "estops",
                "tx_dropped",
                "duplicate_commands",
                "markers_resent",
                "batches",
                "windows",
            ),
            0,
        )
        self._v2 = False  # a COMMAND_BATCH came since the last CONFIG: the firmware runs v2
        self._mask_units: dict[int, frozenset[int]] = {}  # a batch's robot mask -> its team robots
        self.announce()

    # -- the radio's channel model (called by the firmware's radio port, once per transaction) ----
    def _channel(
        self, idx: int, body_len: int, ack_len: int, retries: int, retry_delay: int, data_rate: int
    ) -> int:
        try:
            link = self._links[idx] if idx >= 0 else self._ghost
            ex = link.exchange(body_len, ack_len, retries, retry_delay, data_rate)
            return pack_exchange(
                ex.attempts, ex.delivered, ex.acked, link.signal_ok, ex.arrival_us, ex.duration_us
            )
        except BaseException as exc:
            self._callback_error = exc
            return 1  # one attempt, nothing delivered

    # -- host -> gateway ----------------------------------------------------------------------
    def receive(self, data: bytes | bytearray | memoryview) -> None:
        """Consume bytes from the host (any chunking).  Never raises for bad input."""
        data = bytes(data)
        if not data:
            return
        native = self.native
        host = self.policy == "host"
        pos = prev_end = 0
        counters = self.counters
        for end, mid, robot, seq in native.sniff(data):
            if mid == _COMMAND_ID:
                if robot < 0:  # out of range: the firmware answers it
                    prev_end = end
                    continue
                if robot not in self._team_set:
                    counters["unknown_robot"] += 1
                    prev_end = end
                    continue
                if host:
                    if self._last_seq.get(robot) == seq:
                        self._feed(data[pos:end])
                        pos = prev_end = end
                        self._on_copy(robot)
                        continue
                    self._last_seq[robot] = seq
                counters["commands"] += 1
                if host:
                    if robot in self._batch:
                        self._feed(data[pos:prev_end])
                        pos = prev_end
                        self._expected = frozenset(self._batch)  # the host has dropped the missing robots
                        self.tick()
                    self._batch.add(robot)
                    expected = self._expected if self._expected is not None else self._team_set
                    if self._batch.issuperset(expected):
                        self._feed(data[pos:end])
                        pos = end
                        self._expected = frozenset(self._batch)
                        self.tick()
            elif mid == _BATCH_ID:
                if robot == -1:  # a bad or empty batch: the firmware answers or ignores it
                    prev_end = end
                    continue
                units = self._mask_units.get(robot)
                if units is None:
                    mask = robot & 0xFFFFFFFF
                    units = frozenset(r for r in range(ADDRESS_SPACE) if mask >> r & 1) & self._team_set
                    self._mask_units[robot] = units
                if not units:  # no team robot in it: the firmware refuses every unit, nothing runs
                    counters["unknown_robot"] += 1
                    prev_end = end
                    continue
                self._v2 = True
                counters["batches"] += 1
                if host:
                    key = (seq >> 24) & 0x1F
                    ctr = (seq >> 8) & 0xFFFF
                    if self._last_seq.get(key) == ctr:  # a copy of a batch already relayed
                        # not fed to the firmware (unlike a COMMAND's copy, which only replaces
                        # the held command by itself): the board would broadcast it again, the
                        # robots drop it as a replay, and the lockstep would split the next
                        # period's physics at its arrival -- a lockstep result would depend on
                        # how often the host resent
                        start = data.rfind(b"\x00", prev_end, end - 1) + 1 or prev_end  # its first byte
                        self._feed(data[pos:start])  # what came before it (damaged frames too)
                        pos = prev_end = end
                        self._on_batch_copy(units)
                        continue
                    self._last_seq[key] = ctr
                    if seq & _BATCH_FIRST and self._batch:  # a new host tick: run the last one
                        self._feed(data[pos:prev_end])
                        pos = prev_end
                        self._expected = frozenset(self._batch)
                        self.tick()
                    self._batch |= units
                    expected = self._expected if self._expected is not None else self._team_set
                    if self._batch.issuperset(expected):
                        self._feed(data[pos:end])
                        pos = end
                        self._expected = frozenset(self._batch)
                        self.tick()
            elif mid == _HELLO_ID:
                counters["hellos"] += 1
                if host:  # a new host session: forget the last one's lockstep state
                    self._batch.clear()
                    self._expected = None
                    self._last_seq.clear()
                    self._consumed = frozenset()
                    self._resent.clear()
            elif mid == _ESTOP_ID:
                counters["estops"] += 1
                if host:
                    self._feed(data[pos:end])
                    pos = end
                    self.tick()
            elif mid == _CONFIG_ID:
                counters["configs"] += 1
                self._feed(data[pos:end])
                pos = end
                self._team = native.team()
                self._team_set = frozenset(self._team)
                self.tick_us = native.tick_us()
                self._batch &= self._team_set
                self._expected = None
                self._v2 = False  # the firmware leaves v2 on CONFIG, until the next batch
                self._mask_units.clear()
            prev_end = end
        if pos < len(data):
            self._feed(data[pos:])

    def _feed(self, data: bytes) -> None:
        if data:
            out = self.native.feed(data, self.now_us)
            if out:
                self._write(out)

    def _on_copy(self, robot: int) -> None:
        """A copy of the last COMMAND accepted for ``robot`` (host policy): see the module docstring."""
        self.counters["duplicate_commands"] += 1
        if robot in self._batch or robot not in self._consumed:
            return  # the batch in progress already has it
        self._resent.add(robot)
        if self._resent.issuperset(self._consumed):
            self._resent.clear()
            self.counters["markers_resent"] += 1
            self._write(self._marker)

    def _on_batch_copy(self, robots: frozenset[int]) -> None:
        """A copy of a COMMAND_BATCH already relayed (host policy): as :meth:`_on_copy`."""
        self.counters["duplicate_commands"] += 1
        if self._batch & robots or not robots <= self._consumed:
            return
        self._resent |= robots
        if self._resent.issuperset(self._consumed):
            self._resent.clear()
            self.counters["markers_resent"] += 1
            self._write(self._marker)

    def config_frame(self, robots: Sequence[int] | None = None, tick_us: int = DEFAULT_TICK_US) -> bytes:
        """A CONFIG frame with the shared defaults for ``robots`` (default: every robot in reach),
        what a host sends after its HELLO (for tools and tests that drive the gateway directly)."""
        team = self.robots.keys() if robots is None else robots
        return encode_frame(
            Config(
                channel=DEFAULT_CHANNEL,
                data_rate=DEFAULT_DATA_RATE,
                tick_us=tick_us,
                retries=DEFAULT_RETRIES,
                retry_delay=DEFAULT_RETRY_DELAY,
                robot_mask=sum(1 << a for a in team),
                address_base=DEFAULT_ADDRESS_BASE,
            )
        )

    def reboot(self) -> None:
        """Power-cycle the gateway (not the robots): the firmware boots as on the board, with no
        team until a CONFIG comes, sends READY, and every counter restarts."""
        self._ready_frame = self.native.begin(self.now_us)
        self.native.reset_sniffer()
        self._write(self._ready_frame)
        self.decoder = DecoderView(self)
        self._team = self.native.team()
        self._team_set = frozenset(self._team)
        self.tick_us = self.native.tick_us()
        self._batch.clear()
        self._expected = None
        self._last_seq.clear()
        self._consumed = frozenset()
        self._resent.clear()
        self._v2 = False
        self._mask_units.clear()

    # -- gateway -> host ----------------------------------------------------------------------
    def announce(self) -> None:
        """Queue the firmware's READY again (at start, on a new client)."""
        self._write(self._ready_frame)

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
        """The addresses in the firmware's team (its CONFIG's robot_mask), ascending."""
        return list(self._team)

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
        while self.now_us + self.tick_us <= self._target_us:
            self.tick()
            ran += 1
        return ran

    def tick(self) -> None:
        """One tick period: the firmware's radio tick, then physics to the period's end, then output."""
        t0 = self.now_us
        t1 = t0 + self.tick_us
        for link in self._bursty:
            link.advance_channel(self.tick_us)
        if self.policy == "host":
            self._consumed = frozenset(self._batch)
            self._resent.clear()
        self._batch.clear()
        out, stats_off, deliveries, _ = self.native.tick(t0)
        if self._callback_error is not None:
            exc, self._callback_error = self._callback_error, None
            raise SimRobotError(f"the radio channel model failed: {exc}") from exc
        if self.world is not None:  # the nominal robots, in one compiled call
            self.world.step(t0, t1, len(deliveries))
            robots = self.world.python_robots
        else:
            robots = list(enumerate(self._robot_list))
        if not deliveries:
            for _, robot in robots:
                robot.advance(t0, t1)
        elif robots:
            by_robot: dict[int, list[tuple[int, bytes]]] = {}
            for idx, t, body in deliveries:
                by_robot.setdefault(idx, []).append((min(max(t, t0), t1), body))
            for idx, robot in robots:
                got = by_robot.get(idx)
                if got is None:
                    robot.advance(t0, t1)
                elif len(got) == 1:
                    robot.advance(t0, t1, got[0][0], got[0][1])
                else:  # two bodies in one period (an ESTOP's extra tick before the regular one)
                    start = t0
                    for k, (t, body) in enumerate(got):
                        end = got[k + 1][0] if k + 1 < len(got) else t1
                        robot.advance(start, end, t, body)
                        start = end
        if self._v2:  # radio schedule v2: the robots' UPLINKs in their slots, then LINK_STATS
            wout, wstats, ran, _ = self.native.window()
            if self._callback_error is not None:
                exc, self._callback_error = self._callback_error, None
                raise SimRobotError(f"the radio channel model failed: {exc}") from exc
            if ran:
                self.counters["windows"] += 1
                if wstats >= 0:
                    if stats_off >= 0:  # an ESTOP's v1 tick ran too: one marker per period
                        out = out[:stats_off]
                    stats_off = len(out) + wstats
                out += wout
        if self.security is not None:  # rogue uplinks: relayed after the tick's genuine ones
            rogue = self.security.after_tick(t0, t1, deliveries, out)
            if rogue and stats_off >= 0:
                out = out[:stats_off] + rogue + out[stats_off:]
                stats_off += len(rogue)
            elif rogue:
                out += rogue
        self.now_us = t1
        self._target_us = max(self._target_us, t1)
        self.counters["ticks"] += 1
        poses = self._poses(t1) if self.send_pose else b""
        if stats_off >= 0:
            self._marker = out[stats_off:]
            self._write(out[:stats_off] + poses + self._marker if poses else out)
        else:
            self._write(out + poses)

    def _poses(self, t_us: int) -> bytes:
        ms = (t_us // 1000) & 0xFFFF
        if self.world is not None:
            measured = self.world.poses(self._team, ms)
            if not measured:
                return b""
            return self.native.encode_frames(_POSE_ID, measured, _POSE_SIZE)
        robots = self.robots
        payloads = []
        for addr in self._team:
            robot = robots.get(addr)
            if robot is not None and robot.pose_enabled:
                payloads.append(_POSE_PACK(addr, ms, *robot.pose_raw()))
        if not payloads:
            return b""
        return self.native.encode_frames(_POSE_ID, b"".join(payloads), _POSE_SIZE)

    # -- observation ------------------------------------------------------------------------------
    def firmware_counters(self) -> dict[str, int]:
        """The gateway firmware's counters (sim_robot.native.GATEWAY_COUNTERS) now."""
        return self.native.counters()

    def slot(self, robot: int) -> dict[str, int] | None:
        """One team robot's radio counters in the firmware (sent, acked, retries, lost, state)."""
        return self.native.slot(robot)

    def status_line(self) -> str:
        """One line for a live display: time, serial counters, each robot's link and pose."""
        c = self.firmware_counters()
        parts = [
            f"t={self.now_us / 1e6:8.2f}s",
            f"rx={c['frames']}",
            f"bad={self.decoder.errors}",
            f"cmd={self.counters['commands']}",
        ]
        for addr in self._team:
            robot = self.robots.get(addr)
            if robot is None:
                continue
            st = robot.state
            fw = robot.firmware
            flag = "E" if fw.estop else "F" if fw.failsafe else "D" if fw.driving else "-"
            slot = self.slot(addr) or {"sent": 0, "lost": 0}
            loss = slot["lost"] / slot["sent"] if slot["sent"] else 0.0
            parts.append(f"r{addr}:{flag}({st.x:+.2f},{st.y:+.2f},{st.phi:+.2f}) loss={loss:.0%}")
        return " ".join(parts)
