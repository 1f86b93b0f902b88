"""The host session's authentication layer for radio schedule v2 (issue 15; docs/security.md).

Every host -> robot unit (a v2 command unit, ESTOP units included) is sealed with the robot's key
and its next host -> robot counter before it goes into a COMMAND_BATCH; every robot -> host unit
(a TELEMETRY_V2 payload: the robot's UPLINK after its id) is opened before anything uses it.  The
gateway relays both verbatim and holds no key.

Layouts (protocol/README.md "Radio leg v2", firmware/src/logic/radio_v2.h)::

    command unit (14 B)    robot duty_left duty_right flags expiry_ms | ctr_lo:u16 tag:4
                           covered: the first 8 bytes; ctr_lo is the command's seq
    TELEMETRY_V2 (31 B)    robot + the 23 TELEMETRY radio field bytes + auth_failures:u8
                           | ctr_lo:u16 tag:4; covered: the first 25 bytes (auth_failures: what
                           the robot refused for authentication, mod 256)

:class:`UnitAuth` wraps :class:`host.link.auth.HostAuth`: it persists the host's counter
reservation beside the key file before a counter is used (fail closed), counts every rejection
per robot, adds up what each robot reports it refused (its UPLINK's ``auth_failures``, unwrapped
between authenticated uplinks), and reports them without any key material
(:meth:`UnitAuth.security`, :meth:`UnitAuth.wrong_key_problem`).
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

from host.link.auth import AuthCounters, HostAuth, LinkState, Opened, OpenStatus, RobotKey
from host.link.errors import AuthError


def keys_file() -> ModuleType:
    """host.keys (the key file's reader and writer), imported on first use: a mission without
    keys, and ``daftc demo``'s start-up, never load it (tests/cli/test_lazy_commands.py)."""
    import host.keys

    return host.keys

COVERED_COMMAND = 8     # robot duty_left duty_right flags expiry_ms
UNIT_SIZE = 14
COVERED_UPLINK = 25     # robot + 23 TELEMETRY field bytes + auth_failures
TELEMETRY_V2_SIZE = 31
AUTH_FAILURES_AT = 24   # the auth_failures byte in a TELEMETRY_V2 payload
#: uplinks from a robot, none of them authentic, before it is reported as having another key
WRONG_KEY_MIN_UPLINKS = 5

__all__ = ["COVERED_COMMAND", "COVERED_UPLINK", "TELEMETRY_V2_SIZE", "UNIT_SIZE", "OpenedUplink",
           "UnitAuth"]


@dataclass(frozen=True)
class OpenedUplink:
    """One TELEMETRY_V2 payload after :meth:`UnitAuth.open_uplink`: ``opened.ok`` says whether
    it may be used; ``robot`` is the robot byte it names (authenticated only when ok)."""

    robot: int
    opened: Opened

    @property
    def ok(self) -> bool:
        return self.opened.ok


class UnitAuth:
    """Seals command units and opens uplinks for one team.

    ``keys``: robot -> :class:`RobotKey` (every team robot needs one: an :class:`AuthError` names
    the robots without).  ``key_path``: the key file, beside which the counter state lives
    (``<keys>.counters``, host/keys.py); None keeps the state in memory (tests, the emulator's
    throw-away key files).
    """

    def __init__(self, keys: Mapping[int, RobotKey], robots: Iterable[int],
                 key_path: str | Path | None = None, *, state: Mapping[int, LinkState] | None = None,
                 persist: Callable[[Mapping[int, LinkState]], None] | None = None) -> None:
        self.robots = list(robots)
        self._key_path = Path(key_path) if key_path is not None else None
        #: without a key path: ``state`` is where the counters start and ``persist`` is told every
        #: reservation before it is used, and the state at a clean end (several gateways sharing
        #: one key file: host/runtime/gateway_auth.py)
        self._persist = persist
        if state is None:
            state = keys_file().load_state(self._key_path) if self._key_path is not None else {}
        self.auth = HostAuth(keys, self.robots, state)
        self.foreign = 0   # uplinks naming a robot outside the team (counted, dropped)
        #: robot -> what it reported refusing (auth_failures summed over authenticated uplinks)
        self.robot_reported: dict[int, int] = dict.fromkeys(self.robots, 0)
        self._last_reported: dict[int, int] = {}
        #: told the verdict on every TELEMETRY_V2 payload of the right size (the in-process
        #: emulator's rogue scores its forged uplinks with it)
        self.observer: Callable[[bytes, bool], None] | None = None
        self._reserve()

    @classmethod
    def from_key_file(cls, path: str | Path, robots: Iterable[int]) -> UnitAuth:
        team = list(robots)
        return cls(keys_file().team_keys(path, team), team, path)

    def __repr__(self) -> str:
        return f"UnitAuth(robots={self.robots})"

    def _reserve(self) -> None:
        st = self.auth.reserve()
        if st is not None and self._key_path is not None:
            keys_file().save_state(self._key_path, st)
        elif st is not None and self._persist is not None:
            self._persist(st)

    def seal_command(self, unit: bytes) -> bytes:
        """The 14-byte unit with this robot's trailer (``unit``: 8 covered bytes, or a 14-byte unit
        whose trailer is replaced).  The robot is ``unit[0]``."""
        if len(unit) not in (COVERED_COMMAND, UNIT_SIZE):
            raise AuthError(f"a command unit is {COVERED_COMMAND} or {UNIT_SIZE} bytes, not {len(unit)}")
        self._reserve()
        return self.auth.seal(unit[0], bytes(unit[:COVERED_COMMAND]), cap=UNIT_SIZE)

    def next_seq(self, robot: int) -> int:
        """The ctr_lo (= the command seq) the robot's next sealed unit will carry."""
        if robot not in self.auth.endpoints:
            raise AuthError(f"robot {robot}: not in this team's key set")
        return self.auth.endpoints[robot].tx_next & 0xFFFF

    def open_uplink(self, payload: bytes) -> OpenedUplink:
        """Opens a TELEMETRY_V2 payload (30 bytes).  Anything but ok must be dropped: it is
        counted (per robot, or in ``foreign``) and changes nothing."""
        if len(payload) != TELEMETRY_V2_SIZE:
            robot = payload[0] if payload else -1
            ep = self.auth.endpoints.get(robot)
            if ep is not None:
                ep.counters.too_short += 1
            else:
                self.foreign += 1
            return OpenedUplink(robot, Opened(OpenStatus.TOO_SHORT))
        robot = payload[0]
        if robot not in self.auth.endpoints:
            self.foreign += 1
            if self.observer is not None:
                self.observer(bytes(payload), False)
            return OpenedUplink(robot, Opened(OpenStatus.NO_KEY))
        opened = self.auth.open(robot, bytes(payload))
        if opened.ok:
            self._reserve()  # the send counter may have followed a rebooted robot
            self._robot_reported(robot, payload[AUTH_FAILURES_AT])
        if self.observer is not None:
            self.observer(bytes(payload), opened.ok)
        return OpenedUplink(robot, opened)

    def _robot_reported(self, robot: int, value: int) -> None:
        """Adds what the robot refused since its last authenticated uplink (mod 256: more than
        255 refusals between two authenticated uplinks are under-counted).  The first value
        counts whole: the robot counts from its boot."""
        last = self._last_reported.get(robot)
        self.robot_reported[robot] += value if last is None else (value - last) % 256
        self._last_reported[robot] = value

    def counters(self, robot: int) -> AuthCounters:
        return self.auth.counters(robot)

    def security(self) -> dict[str, int]:
        """Team totals for summaries (no key material): uplinks opened, rejected by reason."""
        total = {"sealed": 0, "opened": 0, "bad_tag": 0, "replayed": 0, "too_short": 0,
                 "foreign": self.foreign, "robot_reported": sum(self.robot_reported.values())}
        for r in self.robots:
            c = self.auth.counters(r)
            total["sealed"] += c.sealed
            total["opened"] += c.opened
            total["bad_tag"] += c.bad_tag
            total["replayed"] += c.replayed
            total["too_short"] += c.too_short
        return total

    def wrong_key_robots(self, min_units: int = WRONG_KEY_MIN_UPLINKS) -> list[int]:
        """Team robots from which ``min_units`` uplinks came and none authenticated."""
        return self.auth.wrong_keys(min_units)

    def wrong_key_problem(self, robot: int) -> str:
        """The error for a robot of :meth:`wrong_key_robots` (names the robot, no key material)."""
        c = self.auth.counters(robot)
        return (f"robot {robot}: its uplinks fail authentication: wrong key? ({c.bad_tag} uplinks "
                "failed, none passed; compare `daftc keys list` with the robot and write its "
                "image again with `daftc keys eeprom --rotate`)")

    def check_keys(self, min_units: int = 10) -> None:
        """Raises :class:`AuthError` naming every robot from which ``min_units`` uplinks came and
        none authenticated (its EEPROM key is not the key file's)."""
        self.auth.check_keys(min_units)

    def state(self) -> dict[int, LinkState]:
        return self.auth.state()

    def save(self) -> None:
        """Persist the counter state at a clean end (no-op without a key file)."""
        if self._key_path is not None:
            keys_file().save_state(self._key_path, self.auth.state())
        elif self._persist is not None:
            self._persist(self.auth.state())


def ctr_lo(unit: bytes) -> int:
    """The ctr_lo of a sealed 14-byte command unit (its seq)."""
    (lo,) = struct.unpack_from("<H", unit, COVERED_COMMAND)
    return int(lo)


# ---- the mission's glue (host/runtime/mission.py) ---------------------------------------------

def _emulator_security(transport: object) -> object | None:
    """The in-process emulator's EmulatorSecurity behind ``transport`` (through wrappers), or
    None (a real gateway, a pty, a socket, an emulator without a security model)."""
    from host.runtime.ground_truth import _emulator

    found = _emulator(transport)
    if found is None:
        return None
    gw = found[1]
    for _ in range(4):
        sec = getattr(gw, "security", None)
        if sec is not None:
            return sec
        gw = getattr(gw, "gateway", None)
        if gw is None:
            break
    return None


def unit_auth_for(key_file: str | Path | None, robots: Iterable[int],
                  transport: object | None = None) -> UnitAuth | None:
    """The mission's authentication: an in-process emulator whose robots are keyed
    (``auth:`` in its scenario) gives its keys (they exist only in this process); else the lab's
    key file (``auth.keys``); else None (unauthenticated: robots without a key run the legacy
    NullAuth, docs/security.md).  A team robot without a key is an AuthError naming it."""
    team = list(robots)
    sec = _emulator_security(transport) if transport is not None else None
    keys = getattr(sec, "keys", None) if sec is not None else None
    if keys:
        auth = UnitAuth(keys, team)
        observe = getattr(sec, "observe_host", None)
        if observe is not None:  # its rogue's forged uplinks are scored by this host's verdicts
            observe()
            auth.observer = sec.host_verdict  # type: ignore[union-attr]
        return auth
    if key_file:
        return UnitAuth.from_key_file(key_file, team)
    return None


def session_hooks(auth: UnitAuth | None) -> dict[str, object]:
    """GatewaySession's keyword arguments: seal every v2 command unit, open every TELEMETRY_V2."""
    if auth is None:
        return {}
    return {"seal": lambda robot, unit: auth.seal_command(unit),
            "open_uplink": lambda robot, payload: auth.open_uplink(payload).ok}


def per_robot(auth: UnitAuth) -> dict[str, dict[str, int]]:
    """Per robot: the host's verdicts on its uplinks and what it reported it refused."""
    return {str(r): {"sealed": c.sealed, "opened": c.opened, "bad_tag": c.bad_tag,
                     "replayed": c.replayed, "robot_reported": auth.robot_reported.get(r, 0)}
            for r in auth.robots for c in (auth.counters(r),)}


def security_record(k: int, auth: UnitAuth) -> dict[str, object]:
    """The run log's ``/security`` record of tick k (host/runtime/log_schemas.py)."""
    return {"k": k, "host": auth.security(), "robots": per_robot(auth)}


def security_summary(auth: UnitAuth | None, transport: object | None,
                     uplinks_refused: int = 0) -> dict[str, object]:
    """summary.json's ``security``: ``forged_rejected``, ``replayed_rejected``, ``accepted_forged``
    (the emulator's rogue transmitter, scored by the robots it attacked; 0 without one), the
    host's own verdicts on the robots' uplinks, and per robot the robot's refusal counters (on the
    emulator).  Never any key material."""
    out: dict[str, object] = {"authenticated": auth is not None,
                              "forged_rejected": 0, "replayed_rejected": 0, "accepted_forged": 0}
    sec = _emulator_security(transport) if transport is not None else None
    if sec is not None:
        emu = sec.summary()  # type: ignore[attr-defined]
        out.update({k: emu[k] for k in ("forged_rejected", "replayed_rejected", "accepted_forged")})
        out["rogue"] = {k: v for k, v in emu.items()
                        if k.startswith(("sent_", "uplink_", "rogue_"))}
        out["robots"] = emu["robots"]
    if auth is not None:
        out["host"] = dict(auth.security(), uplinks_refused=uplinks_refused)
        out["host_per_robot"] = per_robot(auth)
        out["wrong_key"] = [auth.wrong_key_problem(r) for r in auth.wrong_key_robots()]
    return out
