"""Several emulated gateways on one team: ``sim://NAME?gateway=K`` (issue 16).

A *multi-gateway scenario* (a shipped one in ``sim_robot/scenarios/multi/``, or any file with a
top-level ``gateways:``) lists the gateways, each on its own radio channel with its robots::

    name: four_gateways
    seed: 1
    duration: 20.0
    tick_ms: 10
    pose: true
    defaults: {...}                  # as in a scenario (sim_robot/scenario.py): every robot's sections
    gateways:
      - channel: 70                  # its nRF24 channel (0..125), distinct per gateway
        robots:
          - {id: 1, radio_id: 0, pose: [0.0, 0.0, 0.0]}   # id: the TEAM id (0..255, the host's);
                                     #   radio_id: its address on this gateway (0..31; default: id);
                                     #   any other key as a scenario's robot (params, link, ...)
    faults:
      - {robot: 17, wheel: right, kind: loce, loce: 0.4, at: 5.0}   # by team id
    auth: {keys: generate}           # optional: every gateway's robots keyed (issue 15), fresh keys

Each gateway is a :class:`~sim_robot.gateway.Gateway` of its own (the firmware's gateway logic,
its robots listening on their radio ids), built from the part of the scenario it serves; they
share the scenario, its seed and one time base (every gateway is advanced to the same simulated
time by the host's clock).  The emulated robots do not interact physically, so stepping each
gateway's robots with it is the one world's physics.  Gateway ``g`` draws its robots' random
streams from ``seed + SEED_STRIDE * g`` (a robot's streams derive from the seed and its radio id,
:func:`sim_robot.world.robot_streams`; the stride keeps equal radio ids on two gateways apart).

Channels: each gateway's robots listen on its ``channel`` (as robots built for that gateway), so a
host whose CONFIG names another channel reaches none of them (every exchange lost), as on the air.
The emulated radio has no interference model: robots of another gateway are never heard, whatever
the channels.

``daftc sim --scenario NAME --gateway K`` serves gateway K alone on a pty or socket (one process
per gateway: the same robots, seed and physics as in process).  ``sim://NAME?gateway=K``
(host/link/inprocess.py) opens gateway K in the host's process; every open of the same NAME and
seed while one is open reaches the same gateways (a reopened port reaches the same board, which
resets: :meth:`MultiWorld.open`) until the mission that opened them ends
(:meth:`MultiWorld.release`).  :meth:`MultiWorld.unplug` pulls a gateway's "USB cable" for a
stretch of simulated time: its port's reads and writes fail and it cannot be opened, while the
gateway and its robots run on (their commands expire: the robots' failsafe stops them).

Errors: a malformed file raises :class:`~sim_robot.errors.ScenarioError` naming the key
(``gateways[1].robots[3].radio_id``) and its line; a robot section that a scenario refuses is
reported with the part's name (``... gateways[1]``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from sim_robot.errors import ScenarioError
from sim_robot.scenario import SCENARIO_DIR, Scenario, parse_scenario

MULTI_DIR = SCENARIO_DIR / "multi"
SEED_STRIDE = 1_000_003
MAX_TEAM_ID = 255
MAX_RADIO_ID = 31
MAX_CHANNEL = 125
_TOP = ("name", "description", "seed", "duration", "tick_ms", "pose", "defaults", "gateways", "faults",
        "auth")
_PASSED = ("tick_ms", "pose", "defaults", "auth")  # copied into each gateway's part as they are


@dataclass(frozen=True)
class GatewayPart:
    """One gateway of a multi-gateway scenario: its channel, its robots (team id -> radio id) and
    the scenario it runs (robots by radio id, their faults)."""

    channel: int
    team_ids: tuple[int, ...]
    radio_ids: tuple[int, ...]
    scenario: Scenario

    def radio_of(self) -> dict[int, int]:
        return dict(zip(self.team_ids, self.radio_ids, strict=True))


@dataclass(frozen=True)
class MultiScenario:
    name: str
    source: str
    seed: int
    duration: float | None
    parts: tuple[GatewayPart, ...]

    @property
    def team(self) -> list[int]:
        """Every team id, in gateway order."""
        return [r for p in self.parts for r in p.team_ids]


def _line(node: yaml.Node) -> int:
    return int(node.start_mark.line) + 1


def _items(node: yaml.Node) -> dict[str, yaml.Node]:
    return {k.value: v for k, v in node.value} if isinstance(node, yaml.MappingNode) else {}


def _int(node: yaml.Node, source: str, key: str, lo: int, hi: int) -> int:
    try:
        value = yaml.safe_load(yaml.serialize(node))
    except yaml.YAMLError:
        value = None
    if type(value) is not int or not lo <= value <= hi:
        raise ScenarioError(source, key, _line(node), f"must be an integer in {lo}..{hi}, got {node.value!r}")
    return value


def parse_multi(text: str, source: str = "<string>", default_name: str = "multi") -> MultiScenario:
    """Parse a multi-gateway scenario (module docstring); ScenarioError names the key and line."""
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ScenarioError(source, "(syntax)", 0, f"not valid YAML: {exc}") from exc
    if not isinstance(root, yaml.MappingNode) or not isinstance(data, dict):
        raise ScenarioError(source, "(top level)", 1, "must be a mapping with a gateways: list")
    top = _items(root)
    for key, node in top.items():
        if key not in _TOP:
            raise ScenarioError(source, key, _line(node), f"unknown key; known: {', '.join(_TOP)}")
    auth = data.get("auth")
    if "auth" in top and not (isinstance(auth, dict) and auth.get("keys") == "generate"):
        # a key file names team ids, each gateway's robots are keyed by radio id: only fresh keys
        raise ScenarioError(source, "auth", _line(top["auth"]),
                            "a multi-gateway scenario takes auth: {keys: generate} only (fresh keys per "
                            "gateway's robots, held by the in-process host)")
    gnodes = top.get("gateways")
    if not isinstance(gnodes, yaml.SequenceNode) or not gnodes.value:
        raise ScenarioError(source, "gateways", _line(top.get("gateways", root)),
                            "a multi-gateway scenario needs a non-empty list of gateways")
    seed = _int(top["seed"], source, "seed", 0, 2**32 - 1) if "seed" in top else 0
    owner: dict[int, int] = {}
    channels: dict[int, int] = {}
    layout: list[tuple[int, list[int], list[int], list[dict[str, Any]]]] = []
    for g, (gnode, gdata) in enumerate(zip(top["gateways"].value, data["gateways"], strict=True)):
        where = f"gateways[{g}]"
        items = _items(gnode)
        for key, node in items.items():
            if key not in ("channel", "robots"):
                raise ScenarioError(source, f"{where}.{key}", _line(node),
                                    "unknown key; known: channel, robots")
        if "channel" not in items:
            raise ScenarioError(source, where, _line(gnode), "needs a channel (0..125)")
        channel = _int(items["channel"], source, f"{where}.channel", 0, MAX_CHANNEL)
        if channel in channels:
            raise ScenarioError(source, f"{where}.channel", _line(items["channel"]),
                                f"channel {channel} is gateways[{channels[channel]}]'s too")
        channels[channel] = g
        rnodes = items.get("robots")
        if not isinstance(rnodes, yaml.SequenceNode) or not rnodes.value:
            raise ScenarioError(source, f"{where}.robots", _line(rnodes or gnode), "needs a list of robots")
        teams: list[int] = []
        radios: list[int] = []
        robots: list[dict[str, Any]] = []
        for k, (rnode, rdata) in enumerate(zip(rnodes.value, gdata["robots"], strict=True)):
            rwhere = f"{where}.robots[{k}]"
            ritems = _items(rnode)
            if "id" not in ritems:
                raise ScenarioError(source, rwhere, _line(rnode), "needs 'id' (the robot's team id)")
            team = _int(ritems["id"], source, f"{rwhere}.id", 0, MAX_TEAM_ID)
            if team in owner:
                raise ScenarioError(source, f"{rwhere}.id", _line(ritems["id"]),
                                    f"robot {team} is already on gateways[{owner[team]}]")
            owner[team] = g
            radio = (_int(ritems["radio_id"], source, f"{rwhere}.radio_id", 0, MAX_RADIO_ID)
                     if "radio_id" in ritems else team)
            if radio > MAX_RADIO_ID:
                raise ScenarioError(source, f"{rwhere}.id", _line(ritems["id"]),
                                    f"team id {team} is no radio id (0..31): give radio_id")
            if radio in radios:
                raise ScenarioError(source, f"{rwhere}.radio_id", _line(ritems.get("radio_id", rnode)),
                                    f"radio id {radio} is used twice on this gateway")
            teams.append(team)
            radios.append(radio)
            robots.append({**{key: v for key, v in rdata.items() if key != "radio_id"}, "id": radio})
        layout.append((channel, teams, radios, robots))
    faults = data.get("faults") or []
    fnodes = top["faults"].value if "faults" in top and isinstance(top["faults"], yaml.SequenceNode) else []
    by_gateway: dict[int, list[dict[str, Any]]] = {}
    for k, (fnode, f) in enumerate(zip(fnodes, faults, strict=True)):
        items = _items(fnode)
        if not isinstance(f, dict) or "robot" not in items:
            raise ScenarioError(source, f"faults[{k}]", _line(fnode), "needs 'robot' (a team id)")
        robot = _int(items["robot"], source, f"faults[{k}].robot", 0, MAX_TEAM_ID)
        if robot not in owner:
            raise ScenarioError(source, f"faults[{k}].robot", _line(items["robot"]),
                                f"robot {robot} is on no gateway")
        g = owner[robot]
        by_gateway.setdefault(g, []).append({**f, "robot": layout[g][2][layout[g][1].index(robot)]})
    name = str(data.get("name", default_name))
    parts = []
    for g, (channel, teams, radios, robots) in enumerate(layout):
        sub: dict[str, Any] = {"name": f"{name}.gateway{g}", "seed": seed + SEED_STRIDE * g, "robots": robots}
        if data.get("duration") is not None:
            sub["duration"] = data["duration"]
        sub.update({key: data[key] for key in _PASSED if key in data})
        if g in by_gateway:
            sub["faults"] = by_gateway[g]
        try:
            scenario = parse_scenario(yaml.safe_dump(sub, sort_keys=False), f"{source} gateways[{g}]",
                                      default_name=sub["name"])
        except ScenarioError as exc:  # a robot or defaults section: the part's own keys
            raise ScenarioError(source, f"gateways[{g}]", _line(top["gateways"].value[g]),
                                f"(robot ids there are radio ids) {exc}") from exc
        parts.append(GatewayPart(channel, tuple(teams), tuple(radios), scenario))
    duration = data.get("duration")
    return MultiScenario(name, source, seed, None if duration is None else float(duration), tuple(parts))


def load_multi(name_or_path: str | Path) -> MultiScenario:
    """A shipped multi-gateway scenario by name (a file in sim_robot/scenarios/multi/) or a file."""
    path = Path(name_or_path)
    if not path.is_file():
        candidate = MULTI_DIR / f"{name_or_path}.yaml"
        if not candidate.is_file():
            shipped = sorted(p.stem for p in MULTI_DIR.glob("*.yaml"))
            raise ScenarioError(str(name_or_path), "(file)", 0, "no such file, and not a shipped "
                                f"multi-gateway scenario; shipped: {', '.join(shipped)}")
        path = candidate
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(path), "(file)", 0, f"cannot read: {exc}") from exc
    return parse_multi(text, str(path), default_name=path.stem)


def part_gateway(scenario: MultiScenario, g: int, seed: int | None = None, policy: str = "explicit") -> Any:
    """Gateway ``g`` of ``scenario`` alone (its robots listening on its channel; seed as in the
    module docstring): what ``daftc sim --gateway g`` serves, one process per gateway."""
    if not 0 <= g < len(scenario.parts):
        raise ScenarioError(scenario.source, "gateway", 0, f"gateway {g} does not exist: this scenario "
                            f"has gateways 0..{len(scenario.parts) - 1}")
    part = scenario.parts[g]
    base = scenario.seed if seed is None else seed
    gw = part.scenario.gateway(policy=policy, seed=base + SEED_STRIDE * g)
    for robot in gw.robots.values():  # built for its gateway's channel
        robot.firmware.native.set_channel(part.channel)
    return gw


@dataclass
class MultiWorld:
    """The gateways of one multi-gateway scenario run (module docstring)."""

    scenario: MultiScenario
    seed: int | None = None
    policy: str = "explicit"
    gateways: list[Any] = field(default_factory=list)
    opened: list[int] = field(default_factory=list)  # opens so far, per gateway
    open_now: list[int] = field(default_factory=list)  # transports open now, per gateway
    cuts: dict[int, tuple[float, float | None]] = field(default_factory=dict)  # gateway -> [start, end) s

    def __post_init__(self) -> None:
        self.gateways = [part_gateway(self.scenario, g, self.seed, self.policy)
                         for g in range(len(self.scenario.parts))]
        self.opened = [0] * len(self.gateways)
        self.open_now = [0] * len(self.gateways)

    def unplug(self, gateway: int, start_s: float, end_s: float | None = None) -> None:
        """Gateway ``gateway``'s port fails from ``start_s`` to ``end_s`` (None: for good), in
        simulated seconds (module docstring)."""
        self.cuts[gateway] = (start_s, end_s)

    def unplugged(self, gateway: int) -> bool:
        cut = self.cuts.get(gateway)
        if cut is None:
            return False
        now = self.gateways[gateway].now_us  # whole µs: no rounding at the cut's ends
        return round(cut[0] * 1e6) <= now and (cut[1] is None or now < round(cut[1] * 1e6))

    def open(self, gateway: int) -> Any:
        """Gateway ``gateway`` for a new port; a reopen resets it (READY, no team until CONFIG)."""
        if not 0 <= gateway < len(self.gateways):
            raise ScenarioError(self.scenario.source, "gateway", 0, f"gateway {gateway} does not exist: "
                                f"this scenario has gateways 0..{len(self.gateways) - 1}")
        gw = self.gateways[gateway]
        if self.opened[gateway]:
            gw.reboot()  # an Arduino resets when its port opens
        self.opened[gateway] += 1
        self.open_now[gateway] += 1
        return gw

    def close(self, gateway: int) -> None:
        """A port of ``gateway`` closed (a reconnect reopens it: the world stays)."""
        self.open_now[gateway] -= 1

    def release(self) -> None:
        """The run is over (the mission's end): the next open of this scenario and seed starts a
        new world.  Closing every port is not enough: a reconnect closes before it reopens."""
        key = _key(self.scenario.source, self.seed, self.policy)
        if _WORLDS.get(key) is self:
            del _WORLDS[key]


_WORLDS: dict[tuple[str, int | None, str], MultiWorld] = {}


def _key(source: str, seed: int | None, policy: str) -> tuple[str, int | None, str]:
    return (str(Path(source).resolve()) if Path(source).is_file() else source, seed, policy)


def world(name_or_path: str | Path, seed: int | None = None, policy: str = "explicit") -> MultiWorld:
    """The world of ``name_or_path`` and ``seed`` that ports share, or a new one (kept until
    :meth:`MultiWorld.release`: a mission releases its worlds at its end)."""
    scenario = load_multi(name_or_path)
    key = _key(scenario.source, seed, policy)
    found = _WORLDS.get(key)
    if found is None:
        found = _WORLDS[key] = MultiWorld(scenario, seed, policy)
    return found
