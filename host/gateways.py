"""Several gateways in one mission: the lab file's ``gateways:`` section (host.config.LabConfig).

    gateways:                         # optional; without it the mission has the one `gateway:`
      - port: /dev/ttyUSB0            #   each gateway's serial port (or sim://, socket://, a pty)
        channel: 76                   #   its nRF24 channel (0..125); the gateways' channels differ
        robots: [1, 2, 3, 4]          #   the team robots it serves (each robot on exactly one gateway)
        radio_ids: [1, 2, 3, 4]       #   optional: each robot's radio id on this gateway (0..31;
                                      #   default: the team ids), so 64 robots fit 4 gateways x 16
      - port: /dev/ttyUSB1
        channel: 90
        robots: [5, 6, 7, 8]

Everything else about the gateways (baudrate, handshake, silence, link-loss policy, data rate,
retries, address base) is the shared ``gateway:`` section.  Checked here, each error naming the
file, the line and the key (``gateways[1].robots[2]``): ports and channels distinct, at most
MAX_ROBOTS (protocol defaults: 16) robots per gateway, radio ids 0..31 (CONFIG's robot_mask)
distinct on their gateway, every team robot assigned exactly once.

The mission runtime drives them (issue 16; host/runtime/gateway_link.py): one transport, session,
handshake, link watch and reconnect per gateway, team ids translated to each gateway's radio ids;
a lost gateway's robots are unreachable at once while the others drive on (docs/architecture.md,
"Several gateways").  The emulator serves them as ``sim://NAME?gateway=K`` (sim_robot/multi.py).

The pre-arm checks (``daftc check``, ``daftc run``'s ``checks.before_run``) check each gateway in
turn, on its own port and channel, and name it in every verdict (host/check/run.py).  Authenticated
robots (``auth.keys``, or an emulator's keyed robots) run on several gateways: each gateway's units
are sealed with its robots' keys under their radio ids (host/runtime/gateway_auth.py).  Not done
yet: the emulator's fault schedule (the run log's ``/ground_truth`` the figures draw) is not
written for such a run.  ``daftc replay`` of a two-gateway run (with a loss and reconnect) is exact
(tests/multigw); ``daftc sim`` serves one gateway per process.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import protocol.messages
from host.estimation.config_dict import ConfigBase, require

MAX_ROBOTS_PER_GATEWAY = protocol.messages.MAX_ROBOTS
MAX_RADIO_ID = 31  # CONFIG's robot_mask has 32 bits
MAX_TEAM_ID = 255  # with gateways: team ids (the bus's robot ids) up to this


@dataclass(frozen=True)
class GatewayEntry(ConfigBase):
    port: str
    channel: int
    robots: tuple[int, ...]
    radio_ids: tuple[int, ...] = ()  # () = the team ids

    def __post_init__(self) -> None:
        require(bool(self.port.strip()), "port", "is empty: give a device such as /dev/ttyUSB1")
        require(0 <= self.channel <= 125, "channel", f"{self.channel} must lie in 0..125")
        require(len(self.robots) >= 1, "robots", "a gateway needs at least one robot")
        require(len(self.robots) <= MAX_ROBOTS_PER_GATEWAY, "robots",
                f"{len(self.robots)} robots: a gateway serves at most {MAX_ROBOTS_PER_GATEWAY}")
        require(len(set(self.robots)) == len(self.robots), "robots", "robot ids must be distinct")
        require(not self.radio_ids or len(self.radio_ids) == len(self.robots), "radio_ids",
                f"{len(self.radio_ids)} radio ids for {len(self.robots)} robots: one per robot")
        hint = "" if self.radio_ids else " (give radio_ids for team ids beyond 31)"
        for k, r in enumerate(self.radio_ids or self.robots):
            key = f"radio_ids[{k}]" if self.radio_ids else f"robots[{k}]"
            require(0 <= r <= MAX_RADIO_ID, key, f"radio id {r} outside 0..{MAX_RADIO_ID}{hint}")
        ids = self.radio_ids or self.robots
        require(len(set(ids)) == len(ids), "radio_ids", "radio ids must be distinct on one gateway")

    def radio_id(self, robot: int) -> int:
        """Robot's radio id on this gateway."""
        k = self.robots.index(robot)
        return (self.radio_ids or self.robots)[k]


def check_gateways(entries: Sequence[GatewayEntry], team: Sequence[int]) -> None:
    """The cross-entry rules of the module docstring; raises ConfigError naming the key."""
    ports: dict[str, int] = {}
    channels: dict[int, int] = {}
    owner: dict[int, int] = {}
    for g, e in enumerate(entries):
        require(e.port not in ports, f"gateways[{g}].port",
                f"{e.port!r} is gateways[{ports.get(e.port)}]'s port too")
        ports[e.port] = g
        require(e.channel not in channels, f"gateways[{g}].channel",
                f"channel {e.channel} is gateways[{channels.get(e.channel)}]'s too: two gateways on one "
                "channel collide")
        channels[e.channel] = g
        for k, r in enumerate(e.robots):
            require(r in team, f"gateways[{g}].robots[{k}]",
                    f"robot {r} is not in the team (robots: {list(team)})")
            require(r not in owner, f"gateways[{g}].robots[{k}]",
                    f"robot {r} is already on gateways[{owner.get(r)}]: each robot on one gateway")
            owner[r] = g
    missing = [r for r in team if r not in owner]
    require(not missing, "gateways", f"robots {missing} are on no gateway: assign every team robot")
