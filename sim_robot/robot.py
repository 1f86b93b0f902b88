"""The robot firmware's command handling, as the emulator applies it (times in integer µs).

Rules (the robot owns safety, docs/architecture.md principle 4):

1. **Newer-seq rule.**  A COMMAND is accepted only if it is the first since boot or its
   ``seq`` is newer than the last accepted one: (seq − last) mod 2¹⁶ in 1..32767.  Anything
   else (the gateway resending a held command, a radio duplicate, a stale reordering) is
   dropped and counted in ``duplicates``; it refreshes no timer.
2. **Enable.**  An accepted COMMAND with the ``enable`` flag drives the motors at its duties
   and clears the latched failsafe and E-STOP.  Without ``enable`` the motors stop and any
   latch stays.
3. **Expiry.**  An accepted command is applied for ``expiry_ms`` after its reception at the
   robot; then the motors stop (status ``command_expired``) until a newer command.
4. **Failsafe.**  When no command has been accepted for ``failsafe_ms`` (default 100 ms)
   the motors stop and ``failsafe`` latches until an accepted command with ``enable``.
   The robot boots with the failsafe latched.
5. **E-STOP.**  An ESTOP body, or a COMMAND with the ``estop`` flag, stops the motors and
   latches ``estop_latched`` until an accepted COMMAND with ``enable`` (and not ``estop``).

After every body it receives, the robot loads its next ACK payload: a TELEMETRY sample
taken at that instant.  The gateway therefore gets, with exchange k's ACK, the sample of
exchange k−1 (one exchange old).  The very first ACK payload after boot is the robot's
READY.  The telemetry's ``last_command_seq`` is the last accepted seq (0 before any).
"""

from __future__ import annotations

from dataclasses import dataclass

from protocol import (
    PROTOCOL_VERSION,
    SCHEMA_HASH,
    Capabilities,
    Command,
    CommandFlags,
    Estop,
    Ready,
    Role,
    Telemetry,
    TelemetryStatus,
)
from protocol.schema import load_definition
from sim_robot.errors import ParameterError
from sim_robot.sensors import BATTERY_SCALE

#: raw duty at full scale (COMMAND.duty_* is in 1/255 of the supply)
DUTY_FULL_SCALE = 255
_ENABLE = int(CommandFlags.ENABLE)
_ESTOP = int(CommandFlags.ESTOP)
_ST_FAILSAFE = int(TelemetryStatus.FAILSAFE)
_ST_ESTOP = int(TelemetryStatus.ESTOP_LATCHED)
_ST_MOTORS = int(TelemetryStatus.MOTORS_ENABLED)
_ST_EXPIRED = int(TelemetryStatus.COMMAND_EXPIRED)
_TELEMETRY_PACK = Telemetry.RADIO_STRUCT.pack
_TELEMETRY_ID = bytes((Telemetry.MSG_ID,))
_CMD_ID = Command.MSG_ID
_CMD_SIZE = Command.RADIO_BODY_SIZE
_CMD_UNPACK = Command.RADIO_STRUCT.unpack_from
_ESTOP_ID = Estop.MSG_ID
_ESTOP_SIZE = Estop.RADIO_BODY_SIZE
_CMD_FIELDS = {f.name: f for f in load_definition().by_name["COMMAND"].fields}
_DUTY_LO, _DUTY_HI = int(_CMD_FIELDS["duty_left"].lo or 0), int(_CMD_FIELDS["duty_left"].hi or 0)
_EXPIRY_LO, _EXPIRY_HI = int(_CMD_FIELDS["expiry_ms"].lo or 0), int(_CMD_FIELDS["expiry_ms"].hi or 0)
_FLAGS_MASK = int(CommandFlags.ENABLE | CommandFlags.ESTOP)

ROBOT_CAPABILITIES = int(
    Capabilities.RADIO
    | Capabilities.MOTORS
    | Capabilities.IMU
    | Capabilities.ENCODERS
    | Capabilities.EMULATED
)


@dataclass(frozen=True)
class FirmwareParams:
    failsafe_ms: int = 100  # no accepted command for this long: motors off, latched
    battery_v: float = 6.0  # reported battery voltage, V
    build_id: int = 0  # reported in the robot's READY

    def __post_init__(self) -> None:
        if not (isinstance(self.failsafe_ms, int) and 1 <= self.failsafe_ms <= 60000):
            raise ParameterError(
                f"firmware.failsafe_ms must be an integer in 1..60000, got {self.failsafe_ms!r}"
            )
        if not 0.0 <= self.battery_v <= 12.75:
            raise ParameterError(f"firmware.battery_v must lie in [0, 12.75] V, got {self.battery_v!r}")


def seq_is_newer(seq: int, last: int) -> bool:
    """COMMAND.seq ordering: newer means (seq − last) mod 2¹⁶ in 1..32767."""
    return 1 <= ((seq - last) & 0xFFFF) <= 32767


class RobotFirmware:
    """One robot's command state machine (see the module docstring)."""

    def __init__(self, params: FirmwareParams, boot_us: int = 0) -> None:
        self.params = params
        self.boot_us = boot_us
        self.last_seq: int | None = None
        self.duty_left = 0  # raw, -255..255, of the accepted command
        self.duty_right = 0
        self.driving = False  # motor outputs driven
        self.expires_us = 0
        self.failsafe_at_us = boot_us + params.failsafe_ms * 1000
        self.failsafe = True  # latched at boot
        self.estop = False
        self.expired = False
        self.telemetry_seq = 0
        self._battery_raw = round(params.battery_v / BATTERY_SCALE)
        # counters
        self.accepted = 0
        self.duplicates = 0
        self.bad_bodies = 0
        self.estops = 0
        self.ack_payload: bytes = Ready(
            protocol_version=PROTOCOL_VERSION,
            schema_hash=SCHEMA_HASH,
            build_id=params.build_id,
            role=int(Role.ROBOT),
            capabilities=ROBOT_CAPABILITIES,
            max_robots=0,
        ).pack_radio()

    # -- commands ---------------------------------------------------------------------------
    def receive(self, body: bytes, t_us: int) -> None:
        """Handle one radio body received at t_us (call :meth:`update` up to t_us first).

        Parsed like the firmware does: exact length, then the definition's range checks;
        a malformed body is counted in ``bad_bodies`` and ignored.
        """
        if len(body) == _CMD_SIZE and body[0] == _CMD_ID:
            seq, duty_left, duty_right, flags, expiry_ms = _CMD_UNPACK(body, 1)
            if (
                _DUTY_LO <= duty_left <= _DUTY_HI
                and _DUTY_LO <= duty_right <= _DUTY_HI
                and not flags & ~_FLAGS_MASK
                and _EXPIRY_LO <= expiry_ms <= _EXPIRY_HI
            ):
                self._command(seq, duty_left, duty_right, flags, expiry_ms, t_us)
                return
        elif len(body) == _ESTOP_SIZE and body[0] == _ESTOP_ID:
            self._estop()
            return
        self.bad_bodies += 1

    def _estop(self) -> None:
        self.estops += 1
        self.estop = True
        self.driving = False

    def _command(
        self, seq: int, duty_left: int, duty_right: int, flags: int, expiry_ms: int, t_us: int
    ) -> None:
        last = self.last_seq
        if last is not None and not 1 <= ((seq - last) & 0xFFFF) <= 32767:  # seq_is_newer, inlined
            self.duplicates += 1
            return
        self.accepted += 1
        self.last_seq = seq
        self.failsafe_at_us = t_us + self.params.failsafe_ms * 1000
        self.expires_us = t_us + expiry_ms * 1000
        self.expired = False
        self.duty_left = duty_left
        self.duty_right = duty_right
        if flags & _ESTOP:
            self._estop()
        elif flags & _ENABLE:
            self.failsafe = False
            self.estop = False
            self.driving = True
        else:
            self.driving = False

    # -- time -------------------------------------------------------------------------------
    def update(self, t_us: int) -> None:
        """Apply the deadlines (expiry, failsafe) reached at t_us."""
        if t_us >= self.failsafe_at_us and not self.failsafe:
            self.failsafe = True
            self.driving = False
        if self.driving and t_us >= self.expires_us:
            self.driving = False
            self.expired = True

    def update_and_next(self, t_us: int) -> int | None:
        """:meth:`update` then :meth:`next_deadline` in one call (the world's hot path)."""
        if t_us >= self.failsafe_at_us and not self.failsafe:
            self.failsafe = True
            self.driving = False
        if not self.driving:
            return None
        if t_us >= self.expires_us:
            self.driving = False
            self.expired = True
            return None
        dl = self.expires_us if self.expires_us < self.failsafe_at_us else self.failsafe_at_us
        return dl if dl > t_us else None

    def next_deadline(self, t_us: int) -> int | None:
        """The next time after t_us at which :meth:`update` changes the outputs, or None."""
        if not self.driving:
            return None
        dl = min(self.expires_us, self.failsafe_at_us)
        return dl if dl > t_us else None

    def duties(self) -> tuple[float, float]:
        """(right, left) duty fractions the motor driver outputs now."""
        if not self.driving:
            return 0.0, 0.0
        return self.duty_right / DUTY_FULL_SCALE, self.duty_left / DUTY_FULL_SCALE

    @property
    def status(self) -> int:
        s = 0
        if self.failsafe:
            s |= _ST_FAILSAFE
        if self.estop:
            s |= _ST_ESTOP
        if self.driving:
            s |= _ST_MOTORS
        if self.expired:
            s |= _ST_EXPIRED
        return s

    # -- telemetry --------------------------------------------------------------------------
    def load_telemetry(
        self, t_us: int, imu: tuple[int, int, int, int, int, int], encoders: tuple[int, int]
    ) -> None:
        """Take a sample at t_us and load it as the next ACK payload."""
        status = (
            (_ST_FAILSAFE if self.failsafe else 0)
            | (_ST_ESTOP if self.estop else 0)
            | (_ST_MOTORS if self.driving else 0)
            | (_ST_EXPIRED if self.expired else 0)
        )
        self.ack_payload = _TELEMETRY_ID + _TELEMETRY_PACK(
            self.telemetry_seq,
            ((t_us - self.boot_us) // 1000) & 0xFFFF,
            self.last_seq or 0,
            *imu,
            encoders[0],
            encoders[1],
            self._battery_raw,
            status,
        )
        self.telemetry_seq = (self.telemetry_seq + 1) & 0xFF
