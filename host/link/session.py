"""The gateway session: the handshake, the radio configuration, and message traffic.

Handshake (protocol/README.md): the host sends HELLO until READY arrives (an
Arduino resets when its port opens, so the host never trusts a fixed delay),
checks the protocol version and schema hash, sends CONFIG and one
ROBOT_ADDRESS per robot, and waits for ERROR(ok) after each.  Waiting goes
through the injected clock, so the same code runs on the wall clock against a
real gateway and in simulated lockstep against the emulator.

After the handshake, :meth:`GatewaySession.poll` decodes what arrived.  A READY
seen again means the gateway reset: the session re-sends the configuration at
once and counts ``gateway_resets``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import protocol
from host.link.errors import HandshakeError, IncompatibleGatewayError, NoGatewayError
from host.link.transport import Transport
from host.runtime.clock import Clock

HELLO_INTERVAL_S = 0.25
POLL_STEP_S = 0.01


@dataclass(frozen=True)
class RadioSettings:
    """What CONFIG tells the gateway."""

    channel: int = 76
    data_rate: int = protocol.DataRate.RATE_2MBPS
    tick_us: int = 10_000
    retries: int = 3
    retry_delay: int = 1
    address_base: bytes = b"daft"  # the robot firmware's build-time default
    robot_addresses: dict[int, bytes] = field(default_factory=dict)  # robot -> 5-byte address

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


class GatewaySession:
    """Owns the decoder and the traffic of one gateway link."""

    def __init__(self, transport: Transport, clock: Clock, robots: Iterable[int],
                 radio: RadioSettings | None = None) -> None:
        self.transport = transport
        self.clock = clock
        self.robots = sorted(set(robots))
        self.radio = radio or RadioSettings()
        self.decoder = protocol.FrameDecoder()
        self.ready: protocol.Ready | None = None
        self.gateway_resets = 0
        self.nacks: list[protocol.Error] = []
        #: how long a handshake poll waits for bytes in wall time: 0 when the clock itself makes the
        #: gateway answer (in-process emulator), > 0 for a gateway in another process or device
        self.read_timeout = 0.0

    # -- handshake ---------------------------------------------------------------------------

    def _wait(self, seconds: float) -> list[protocol.Message]:
        self.clock.sleep_until(self.clock.now() + seconds)
        return self.decoder.feed(self.transport.read(self.read_timeout))

    def _check_ready(self, ready: protocol.Ready) -> None:
        ours = (protocol.PROTOCOL_VERSION, protocol.SCHEMA_HASH)
        theirs = (ready.protocol_version, ready.schema_hash)
        if theirs != ours:
            raise IncompatibleGatewayError(ours, theirs)
        if ready.role != protocol.Role.GATEWAY:
            role = protocol.Role(ready.role).name.lower()
            raise HandshakeError(f"{self.transport.url}: the device says it is a {role}, not a gateway")
        if ready.max_robots and len(self.robots) > ready.max_robots:
            raise HandshakeError(f"{self.transport.url}: the gateway schedules at most {ready.max_robots} "
                                 f"robots, the configuration has {len(self.robots)}")

    def handshake(self, timeout_s: float = 5.0) -> protocol.Ready:
        """READY/HELLO, version check, CONFIG; returns the gateway's READY."""
        self.transport.write(b"\x00")  # close any partial frame a previous session left
        hello = protocol.encode_frame(protocol.Hello(protocol_version=protocol.PROTOCOL_VERSION,
                                                     schema_hash=protocol.SCHEMA_HASH))
        deadline = self.clock.now() + timeout_s
        next_hello = self.clock.now()
        ready: protocol.Ready | None = None
        while ready is None:
            now = self.clock.now()
            if now >= deadline:
                if self.decoder.foreign_ready is not None:
                    raise IncompatibleGatewayError((protocol.PROTOCOL_VERSION, protocol.SCHEMA_HASH),
                                                   self.decoder.foreign_ready)
                got = self.decoder.counters["frames"] + self.decoder.errors
                raise NoGatewayError(
                    f"{self.transport.url}: no READY from a gateway within {timeout_s:g} s "
                    f"({self.transport.bytes_read} bytes, {got} frames received): is the gateway "
                    f"flashed, powered and on this port, at this baud rate?")
            if now >= next_hello:
                self.transport.write(hello)
                next_hello = now + HELLO_INTERVAL_S
            for msg in self._wait(POLL_STEP_S):
                if isinstance(msg, protocol.Ready):
                    ready = msg
                elif isinstance(msg, protocol.Error) and msg.code in (
                        protocol.ErrorCode.VERSION_MISMATCH, protocol.ErrorCode.SCHEMA_MISMATCH):
                    fr = self.decoder.foreign_ready
                    raise IncompatibleGatewayError((protocol.PROTOCOL_VERSION, protocol.SCHEMA_HASH),
                                                   fr if fr else (msg.detail & 0xFF, 0))
            if ready is None and self.decoder.foreign_ready is not None:
                raise IncompatibleGatewayError((protocol.PROTOCOL_VERSION, protocol.SCHEMA_HASH),
                                               self.decoder.foreign_ready)
        self._check_ready(ready)
        self.ready = ready
        self.configure(timeout_s=max(0.5, deadline - self.clock.now()))
        return ready

    def configure(self, timeout_s: float = 1.0) -> None:
        """Send CONFIG and ROBOT_ADDRESS, waiting for ERROR(ok) after each."""
        for msg in self.radio.config_messages(self.robots):
            self.transport.write(protocol.encode_frame(msg))
            deadline = self.clock.now() + timeout_s
            while True:
                answers = [m for m in self._wait(POLL_STEP_S) if isinstance(m, protocol.Error)]
                for ans in answers:
                    if ans.ref_id != msg.MSG_ID:
                        continue
                    if ans.code != protocol.ErrorCode.OK:
                        raise HandshakeError(f"{self.transport.url}: the gateway refused {msg.NAME}: "
                                             f"{protocol.ErrorCode(ans.code).name.lower()} "
                                             f"(detail {ans.detail})")
                    break
                else:
                    if self.clock.now() >= deadline:
                        raise HandshakeError(f"{self.transport.url}: no answer to {msg.NAME} "
                                             f"within {timeout_s:g} s")
                    continue
                break

    # -- traffic -----------------------------------------------------------------------------

    def send(self, messages: Iterable[protocol.Message]) -> None:
        """Encode and write ``messages`` in one write."""
        data = b"".join(protocol.encode_frame(m) for m in messages)
        self.transport.write(data)

    def estop(self, reason: int = 0) -> None:
        self.transport.write(protocol.encode_frame(protocol.Estop(reason=reason)))

    def poll(self) -> list[protocol.Message]:
        """Messages received since the last poll; handles a gateway reset transparently."""
        msgs = self.decoder.feed(self.transport.read(0.0))
        out: list[protocol.Message] = []
        for m in msgs:
            if isinstance(m, protocol.Ready):
                self.gateway_resets += 1
                self._check_ready(m)
                self.ready = m
                self.send(self.radio.config_messages(self.robots))  # the gateway lost its CONFIG
                continue
            if isinstance(m, protocol.Error) and m.code != protocol.ErrorCode.OK:
                self.nacks.append(m)
            out.append(m)
        return out
