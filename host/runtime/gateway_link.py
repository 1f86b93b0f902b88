"""One gateway of a mission: its transport, its session, its link state and its robots.

A mission drives one :class:`GatewayLink` per gateway: the lab file's ``gateway:`` section alone
gives one (its port, every team robot, radio id = team id: nothing is translated, the mission runs
exactly as with a single gateway), a ``gateways:`` section one per entry (host/gateways.py: its
port, its radio channel, its robots and their radio ids).

Per gateway: its own transport (any URL :func:`host.link.open_transport` takes), its own
:class:`~host.link.session.GatewaySession` (handshake, CONFIG with that gateway's channel and
robots), its own :class:`~host.runtime.link_policy.LinkWatch` (silence, LINK LOST) and
:class:`~host.runtime.link_policy.Reconnector`.  Robot ids: the host's team ids (the controller's,
the run log's, up to 255 with ``gateways:``) are translated to the gateway's radio ids (0..31, the
COMMAND's ``robot``) on the way out and back on the way in (TELEMETRY, POSE, LINK_STATS), so the
rest of the mission only ever sees team ids.

A message carrying a team id above 31 is not a valid protocol message any more (its ``robot``
field is 0..31): :func:`retag` builds such copies without the range check; they are only read
(logged, measured), never encoded.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import protocol
from host.errors import ConfigError
from host.link import Transport, open_transport
from host.link.session import GatewaySession, RadioSettings
from host.runtime.link_policy import LinkWatch, Reconnector

if TYPE_CHECKING:
    from host.config import LabConfig

_RETAGGED = (protocol.Telemetry, protocol.Pose, protocol.LinkStats)


def retag(m: Any, robot: int) -> Any:
    """A copy of message ``m`` with ``robot`` in its robot field (no range check: see module)."""
    cls = type(m)
    out = object.__new__(cls)
    for name in cls.__slots__:
        object.__setattr__(out, name, getattr(m, name))
    object.__setattr__(out, "robot", robot)
    return out


@dataclass
class GatewayLink:
    """The state of one gateway link (see the module docstring)."""

    index: int  # position in the lab file's gateways: (0 for the one gateway:)
    port: str
    robots: list[int]  # team ids it serves, in the team's order
    radio_of: dict[int, int]  # team id -> radio id
    transport: Transport
    session: GatewaySession
    link: LinkWatch
    reconnector: Reconnector
    channel: int
    last_sent_t: float | None = None  # mission time of the last COMMAND write that went out
    serial_errors_before: int = 0  # decoder errors of the sessions before a reconnect
    gateway_resets_before: int = 0
    reconnects: int = 0
    team_of: dict[int, int] = field(default_factory=dict)  # radio id -> team id
    identity: bool = True  # radio id == team id for every robot: nothing is translated

    def __post_init__(self) -> None:
        self.team_of = {radio: team for team, radio in self.radio_of.items()}
        self.identity = all(t == r for t, r in self.radio_of.items())

    @property
    def name(self) -> str:
        """How events and reasons name it: ``gateway 1 (sim://a)``."""
        return f"gateway {self.index} ({self.port})"

    def incoming(self, msgs: list[protocol.Message]) -> list[protocol.Message]:
        """Messages from the gateway with team ids in their robot fields (radio ids unknown to this
        gateway's team are left as they are: the mission ignores robots it does not know)."""
        if self.identity:
            return msgs
        team_of = self.team_of
        out: list[protocol.Message] = []
        for m in msgs:
            if isinstance(m, _RETAGGED):
                team = team_of.get(m.robot)
                if team is None:
                    continue  # a robot outside this gateway's team: nothing of ours
                m = retag(m, team)
            out.append(m)
        return out

    def outgoing(self, cmds: Iterable[protocol.Command]) -> list[protocol.Message]:
        """This gateway's COMMANDs, with radio ids (``cmds`` carry team ids)."""
        radio_of = self.radio_of
        if self.identity:
            return [c for c in cmds if c.robot in radio_of]
        return [retag(c, radio_of[c.robot]) for c in cmds if c.robot in radio_of]


def radio_settings_for(base: RadioSettings, channel: int, radio_of: dict[int, int]) -> RadioSettings:
    """The gateway's CONFIG: the shared settings with its channel, its robots' addresses by radio id."""
    addresses = {radio_of[r]: a for r, a in base.robot_addresses.items() if r in radio_of}
    return replace(base, channel=channel, robot_addresses=addresses)


def gateway_plan(cfg: LabConfig, port: str) -> list[tuple[str, int, list[int], dict[int, int]]]:
    """(port, channel, team robots, team id -> radio id) per gateway: the ``gateways:`` entries, or
    the one ``gateway:`` on ``port`` (every team robot, radio id = team id)."""
    if not cfg.gateways:
        return [(port, cfg.gateway.radio.channel, list(cfg.robots), {r: r for r in cfg.robots})]
    team = set(cfg.robots)
    return [(e.port, e.channel, [r for r in cfg.robots if r in e.robots],
             {r: e.radio_id(r) for r in e.robots if r in team}) for e in cfg.gateways]


def group_plan(cfg: LabConfig, plan: list[tuple[str, int, list[int], dict[int, int]]],
               robots: Sequence[int]) -> tuple[list[int], list[tuple[str, int, list[int], dict[int, int]]]]:
    """A group of the team (a team split across processes, host.agent.gateway_group): its robots in
    the team's order and the plan's entries of its gateways.  The group must be whole gateways of
    the lab's ``gateways:`` (a gateway is driven by one process)."""
    group = set(robots)
    outside = sorted(group - set(cfg.robots))
    if outside:
        raise ConfigError("robots", f"robots {outside} are not in the team {list(cfg.robots)}")
    if not cfg.gateways:
        raise ConfigError("gateways", "a group of the team needs the lab's gateways: section (one "
                          "gateway is driven by one process: its robots are one group)")
    split = [e for e in plan if group & set(e[2]) and not set(e[2]) <= group]
    if split:
        raise ConfigError("gateways", f"robots {sorted(group)} split the robots {split[0][2]} of "
                          f"gateway {split[0][0]}: a group is whole gateways")
    return [r for r in cfg.robots if r in group], [e for e in plan if set(e[2]) <= group]


def open_transports(ports: Sequence[str], baudrate: int) -> list[Transport]:
    """Open every gateway's transport; if one fails, close those already open and re-raise."""
    opened: list[Transport] = []
    try:
        for port in ports:
            opened.append(open_transport(port, baudrate=baudrate))
    except BaseException:
        release(opened)
        raise
    return opened


def release(transports: Sequence[Transport]) -> None:
    """Close ``transports`` and end what they share (an in-process multi-gateway world: the next
    mission starts a new one; host/link/inprocess.py)."""
    for t in transports:
        t.close()
        inner: object | None = t
        while inner is not None:  # through wrappers (hostile:...:sim://NAME?gateway=K)
            end = getattr(inner, "release", None)
            if callable(end):
                end()
            inner = getattr(inner, "inner", None)
