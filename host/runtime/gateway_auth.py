"""Radio authentication on several gateways (issues 15 + 16; docs/security.md "Several gateways").

A robot's tag covers its *radio* id (the robot byte on the air, the id the robot itself knows:
firmware/src/logic/radio_v2.h), so each gateway's :class:`~host.link.secure.UnitAuth` is keyed by
that gateway's radio ids.  The lab's key file names *team* robots (``daftc keys generate --robots``
with the lab's ids) and holds the host's counter state by team id.  This module translates:

* :class:`TeamKeyStore` reads the key file once (a team robot without a key: a KeyFileError naming
  it), gives each gateway a UnitAuth over its radio ids with its robots' keys and saved counters,
  and writes the counter state back by team id -- every reservation before it is used, as one
  gateway's UnitAuth does (fail closed), merged with the other gateways' and with robots of the
  file that are not in this team;
* :func:`gateway_auth` gives one gateway's UnitAuth: the in-process emulator's keys when its robots
  are keyed (``auth:`` in the scenario; by radio id already), else the store's, else None;
* :class:`TeamAuth` is what the mission holds with several gateways: the one-gateway UnitAuth's
  reading API (``next_seq``, ``security``, ``counters``, ``wrong_key_robots``, ...) by team id,
  over the gateways' UnitAuths.

Nothing here ever puts key bytes in a message: errors name the robot (team id, gateway, radio id).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from host.link.auth import AuthCounters, LinkState, RobotKey
from host.link.errors import AuthError
from host.link.secure import UnitAuth, keys_file, security_summary, unit_auth_for

__all__ = ["TeamAuth", "TeamKeyStore", "gateway_auth", "team_auths", "team_security_summary"]


class TeamKeyStore:
    """The key file's keys and counter state by team id, shared by the gateways (module docstring)."""

    def __init__(self, key_file: str | Path, team: Sequence[int]) -> None:
        self.path = Path(key_file)
        self.team = list(team)
        self._keys = keys_file().team_keys(self.path, self.team)
        self._state: dict[int, LinkState] = keys_file().load_state(self.path)

    def __repr__(self) -> str:
        return f"TeamKeyStore({self.path}, robots={self.team})"

    def unit_auth(self, radio_of: Mapping[int, int]) -> UnitAuth:
        """One gateway's UnitAuth: ``radio_of`` maps its team robots to their radio ids."""
        team_of = {radio: team for team, radio in radio_of.items()}
        keys = {radio: RobotKey(radio, self._keys[team].secret()) for team, radio in radio_of.items()}
        state = {radio: self._state[team] for team, radio in radio_of.items() if team in self._state}

        def persist(st: Mapping[int, LinkState]) -> None:
            for radio, s in st.items():
                self._state[team_of[radio]] = s
            keys_file().save_state(self.path, self._state)

        return UnitAuth(keys, sorted(radio_of.values()), state=state, persist=persist)


def gateway_auth(radio_of: Mapping[int, int], transport: object | None,
                 store: TeamKeyStore | None) -> UnitAuth | None:
    """One gateway's authentication (module docstring); None: unauthenticated."""
    emulated = unit_auth_for(None, sorted(radio_of.values()), transport) if transport is not None else None
    if emulated is not None:
        return emulated
    return store.unit_auth(radio_of) if store is not None else None


class TeamAuth:
    """Several gateways' UnitAuths read by team id (the mission's ``unit_auth`` with ``gateways:``).

    ``gateways``: per gateway (its name, team id -> radio id, its UnitAuth or None)."""

    def __init__(self, gateways: Sequence[tuple[str, Mapping[int, int], UnitAuth | None]]) -> None:
        self._where: dict[int, tuple[str, int, UnitAuth]] = {}
        self.gateways = list(gateways)
        for name, radio_of, auth in self.gateways:
            if auth is None:
                continue
            for team, radio in radio_of.items():
                self._where[team] = (name, radio, auth)
        self.robots = [r for _, radio_of, auth in self.gateways if auth is not None for r in radio_of]

    def __repr__(self) -> str:
        return f"TeamAuth(robots={self.robots})"

    def _of(self, robot: int) -> tuple[str, int, UnitAuth]:
        found = self._where.get(robot)
        if found is None:
            raise AuthError(f"robot {robot}: not on an authenticated gateway")
        return found

    def keyed(self, robot: int) -> bool:
        return robot in self._where

    def next_seq(self, robot: int) -> int:
        _, radio, auth = self._of(robot)
        return auth.next_seq(radio)

    def counters(self, robot: int) -> AuthCounters:
        _, radio, auth = self._of(robot)
        return auth.counters(radio)

    @property
    def robot_reported(self) -> dict[int, int]:
        return {team: auth.robot_reported.get(radio, 0) for team, (_, radio, auth) in self._where.items()}

    def security(self) -> dict[str, int]:
        total: dict[str, int] = {}
        for _, _, auth in self.gateways:
            if auth is None:
                continue
            for k, v in auth.security().items():
                total[k] = total.get(k, 0) + v
        return total

    def wrong_key_robots(self) -> list[int]:
        out = []
        for _, radio_of, auth in self.gateways:
            if auth is None:
                continue
            bad = set(auth.wrong_key_robots())
            out += [team for team, radio in radio_of.items() if radio in bad]
        return out

    def wrong_key_problem(self, robot: int) -> str:
        name, radio, auth = self._of(robot)
        c = auth.counters(radio)
        return (f"robot {robot} ({name}, radio id {radio}): its uplinks fail authentication: wrong "
                f"key? ({c.bad_tag} uplinks failed, none passed; compare `daftc keys list` with the "
                "robot and write its image again with `daftc keys eeprom --rotate`)")

    def save(self) -> None:
        for _, _, auth in self.gateways:
            if auth is not None:
                auth.save()


def team_auths(key_file: str | Path | None, team: Sequence[int],
               plan: Sequence[tuple[str, int, list[int], dict[int, int]]],
               transports: Sequence[object]) -> list[UnitAuth | None]:
    """Per gateway of ``plan`` (host.runtime.gateway_link.gateway_plan) its UnitAuth or None: the
    emulator's keys where its robots are keyed, else the key file's (read once, shared)."""
    store: TeamKeyStore | None = None
    out: list[UnitAuth | None] = []
    for (_, _, _, radio_of), transport in zip(plan, transports, strict=True):
        auth = unit_auth_for(None, sorted(radio_of.values()), transport)
        if auth is None and key_file:
            if store is None:
                store = TeamKeyStore(key_file, team)
            auth = store.unit_auth(radio_of)
        out.append(auth)
    return out


def team_security_summary(auth: TeamAuth | UnitAuth | None,
                          links: Sequence[tuple[object, Mapping[int, int], int]]) -> dict[str, object]:
    """summary.json's ``security`` with several gateways: the host's verdicts by team id (``auth``)
    and each emulated gateway's (its rogue's scores summed, its robots' refusal counters by team id).
    ``links``: per gateway (its transport, team id -> radio id, its uplinks_refused counter)."""
    out = security_summary(auth, None, sum(n for _, _, n in links))
    robots: dict[str, object] = {}
    rogue: dict[str, int] = {}
    for transport, radio_of, _ in links:
        part = security_summary(None, transport)
        team_of = {str(radio): str(team) for team, radio in radio_of.items()}
        for k in ("forged_rejected", "replayed_rejected", "accepted_forged"):
            out[k] = int(out[k]) + int(part[k])  # type: ignore[call-overload]
        for k, v in dict(part.get("rogue", {})).items():  # type: ignore[call-overload]
            rogue[k] = rogue.get(k, 0) + int(v)
        for radio, counters in dict(part.get("robots", {})).items():  # type: ignore[call-overload]
            robots[team_of.get(str(radio), f"radio {radio}")] = counters
    if robots:
        out["robots"] = robots
    if rogue:
        out["rogue"] = rogue
    return out
