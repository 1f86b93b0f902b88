"""Run a group of a team's agents in this process; the rest of the team runs in other
daftc agent processes (this host or others), over the lab's Zenoh team bus.

    daftc agent --config LAB.yaml --robots 1,2 --peers 1 --listen tcp/127.0.0.1:7447 --out a.json
    daftc agent --config LAB.yaml --robots 3,4 --peers 1 --connect tcp/127.0.0.1:7447 --out b.json

Each process runs a TeamController for its robots (the graph, members and slots of the whole team,
``robots:`` of the lab file), simulates those robots on their own (host.agent.world) and exchanges
e_i, ζ_i and NR_i with the others on the Zenoh key expressions of host.team.bus_zenoh.  With
``--clock lockstep`` (default) the processes tick together in simulated time (the bus's clock
marks), so a team split over processes computes exactly what one process does; ``--clock wall``
ticks every period of wall time from ``--start-at`` (a shared epoch).  The result (per-robot
digest of every command, final poses, deviations, tick compute times, neighbour ages, overruns) is
written to ``--out`` as JSON, atomically.

Through a gateway (issue 16): ``--gateway K`` drives the robots of entry K of the lab's
``gateways:`` through that gateway (host.agent.gateway_group.GroupMission: a mission of those
robots, its GatewayLink on the entry's port, e.g. ``sim://two_gateways?gateway=1`` or a serial
port), one process per gateway, the team bus over Zenoh::

    daftc agent --config LAB.yaml --gateway 0 --peers 1 --listen tcp/127.0.0.1:7447 --out g0.json
    daftc agent --config LAB.yaml --gateway 1 --peers 1 --connect tcp/127.0.0.1:7447 --out g1.json

``--clock auto`` (default) is lockstep when the gateway is the in-process emulator (sim://), the
processes ticking together in simulated time (a split team sends every robot the COMMANDs the
one-process mission sends), and wall otherwise.  The result: the mission's summary (outcome,
reasons: a peer process that died makes it not ``completed``), each robot's COMMAND digest and its
formation members at the end, the bus's counters.  The exit status is 0 when the mission
``completed``, 1 when it ran but did not, 2 for bad input.  The safety filter is refused in a split
team (it would see this process's robots only: ``controller.safety.enabled: false``), and so are
the pre-arm checks (``daftc check`` drives one gateway; they do not run here).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from host.agent.group import CLOCKS, run_group
from host.agent.world import WorldFault
from host.cli_config import duration_seconds
from host.config import load_lab_config
from host.errors import BusError, ConfigError, TeamError
from host.team.bus_registry import make_bus


def _robots(text: str) -> list[int]:
    try:
        out = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: write robot ids separated by commas, e.g. 1,2") from None
    if not out or len(set(out)) != len(out):
        raise argparse.ArgumentTypeError(f"{text!r}: give distinct robot ids, e.g. 1,2")
    return out


def _fault(text: str) -> WorldFault:
    parts = text.split(":")
    try:
        if len(parts) != 4:
            raise ValueError
        return WorldFault(int(parts[0]), parts[1], float(parts[2]), float(parts[3]))
    except (ValueError, TeamError) as exc:
        raise argparse.ArgumentTypeError(f"{text!r}: write ROBOT:right|left:THETA:START_S, e.g. "
                                         f"2:right:0.6:20 ({exc})") from None


def write_json_atomic(path: Path, data: object) -> None:
    """Write ``data`` as JSON to ``path`` through a temporary file renamed into place."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(data, f)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _agent(args: argparse.Namespace) -> int:
    if args.gateway is not None:
        return _gateway_agent(args)
    if args.clock == "auto":
        args.clock = "lockstep"
    lab = load_lab_config(args.config)
    team = list(lab.robots)
    robots = args.robots or team
    outside = [r for r in robots if r not in team]
    if outside:
        raise TeamError(f"{args.config}: robots {outside} are not in the team robots: {team}")
    bus_cfg = lab.team_bus
    if args.listen is not None or args.connect is not None:
        bus_cfg = replace(bus_cfg, listen=tuple(args.listen or ()), connect=tuple(args.connect or ()))
    split = sorted(robots) != sorted(team)
    if (split or args.peers) and bus_cfg.backend != "zenoh":
        raise BusError(f"{args.config}: team_bus.backend is {bus_cfg.backend!r}: a team split across "
                       "processes needs team_bus.backend: zenoh")
    options = {}
    if bus_cfg.backend == "zenoh":
        options["lockstep_peers"] = args.peers if args.clock == "lockstep" else 0
    bus = make_bus(bus_cfg, team, **options)
    try:
        if args.peers and not bus.wait_peers(args.peers, args.wait):  # type: ignore[attr-defined]
            raise BusError(f"only {len(bus._peers)} of {args.peers} peer agent processes "  # type: ignore[attr-defined]
                           f"appeared on {bus_cfg.key_prefix!r} within {args.wait:g} s")
        duration = args.duration or lab.loop.duration_s
        start = args.start_at if args.start_at is not None else time.time()
        res = run_group(lab.controller, team, robots, bus, duration=duration, dt=lab.loop.period_s,
                        seed=args.seed, faults=args.fault or (), clock=args.clock, wall_start=start)
    finally:
        bus.close()
    data = res.to_json()
    if args.out:
        write_json_atomic(Path(args.out), data)
    print(f"daftc agent: robots {robots} of {team}, {res.ticks} ticks ({args.clock}), "
          f"overruns {res.overruns}, bus {res.bus}")
    return 0


def _gateway_agent(args: argparse.Namespace) -> int:
    """``--gateway K``: this process's mission drives gateway K's robots (module docstring)."""
    from host.agent.gateway_group import GroupMission
    from host.runtime.mission import MissionOptions

    if args.robots is not None:
        raise TeamError("give --gateway K or --robots IDS, not both (a gateway's robots are its group)")
    path = Path(args.config)
    text = path.read_text(encoding="utf-8")
    lab = load_lab_config(args.config)
    if not lab.gateways:
        raise ConfigError("gateways", f"{args.config}: --gateway needs a gateways: section (the "
                          "gateways and their robots)")
    if not 0 <= args.gateway < len(lab.gateways):
        raise ConfigError("gateways", f"{args.config}: --gateway {args.gateway}: the lab has gateways "
                          f"0..{len(lab.gateways) - 1}")
    entry = lab.gateways[args.gateway]
    team = list(lab.robots)
    robots = [r for r in team if r in entry.robots]
    split = robots != team
    if split and lab.controller.safety.enabled:
        raise ConfigError("controller.safety.enabled", f"{args.config}: the safety filter of a team "
                          "split across processes would see this process's robots only; set "
                          "controller.safety.enabled: false to run it split")
    bus_cfg = lab.team_bus
    if args.listen is not None or args.connect is not None:
        bus_cfg = replace(bus_cfg, listen=tuple(args.listen or ()), connect=tuple(args.connect or ()))
    if (split or args.peers) and bus_cfg.backend != "zenoh":
        raise BusError(f"{args.config}: team_bus.backend is {bus_cfg.backend!r}: a team split across "
                       "processes needs team_bus.backend: zenoh")
    clock = args.clock
    if clock == "auto":
        clock = "lockstep" if entry.port.startswith("sim://") else "wall"
    options = {"lockstep_peers": args.peers if clock == "lockstep" else 0}
    if bus_cfg.backend != "zenoh":
        options = {}
    if clock == "wall" and split and args.start_at is None:
        raise TeamError("a team split across processes in wall clock needs --start-at EPOCH: one "
                        "time.time() for every process, far enough ahead for all of them to be ready")
    bus = make_bus(bus_cfg, team, **options)
    try:
        if args.peers and not bus.wait_peers(args.peers, args.wait):  # type: ignore[attr-defined]
            raise BusError(f"only {len(bus._peers)} of {args.peers} peer agent processes "  # type: ignore[attr-defined]
                           f"appeared on {bus_cfg.key_prefix!r} within {args.wait:g} s")
        opts = MissionOptions(lab, "", config_text=text, clock=clock, duration_s=args.duration,
                              robots=robots, bus=bus,
                              metadata={"agent_gateway": str(args.gateway), "team": ",".join(map(str, team))})
        mission = GroupMission(opts, exit_at=args.exit_at,
                               start_at=args.start_at if clock == "wall" else None)
    except BaseException:
        bus.close()
        raise
    result = mission.run()  # closes the bus
    summary = result.summary
    data = {"gateway": args.gateway, "robots": robots, "team": team, "clock": mission.mode,
            "outcome": summary["outcome"], "reasons": summary["reasons"], "ticks": mission.ticks_run,
            "command_digest": {str(r): d for r, d in mission.digests().items()},
            "members": {str(r): m for r, m in mission.members().items()},
            "bus": mission.bus.stats(), "summary": summary}
    if args.out:
        write_json_atomic(Path(args.out), data)
    print(f"daftc agent: gateway {args.gateway} ({entry.port}), robots {robots} of {team}, "
          f"{mission.ticks_run} ticks ({mission.mode}): {summary['outcome']}")
    for r in summary["reasons"]:
        print(f"  - {r['text']}")
    return 0 if summary["outcome"] == "completed" else 1


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("agent", help="run a group of the team's agents in this process (a team split "
                       "across processes over Zenoh)", description=__doc__.split("\n\n")[0])
    p.add_argument("--config", required=True, metavar="LAB.yaml",
                   help="the lab file (robots:, team_bus:)")
    p.add_argument("--robots", type=_robots, metavar="IDS",
                   help="this group's robots, e.g. 3,4 (default: all), simulated here")
    p.add_argument("--gateway", type=int, metavar="K",
                   help="drive the robots of the lab's gateways[K] through that gateway (module docstring)")
    p.add_argument("--peers", type=int, default=0, metavar="N",
                   help="other agent processes of this mission to wait for and tick with (default 0)")
    p.add_argument("--clock", choices=("auto", *CLOCKS), default="auto",
                   help="auto (default): lockstep, but wall with --gateway on a port that is not sim://")
    p.add_argument("--start-at", type=float, metavar="EPOCH",
                   help="wall clock: the shared start, time.time() (a split team with --gateway: required)")
    p.add_argument("--duration", type=duration_seconds, metavar="S",
                   help="default: the lab's loop.duration_s")
    p.add_argument("--seed", type=int, default=1, help="the simulated robots' noise seed (default 1)")
    p.add_argument("--fault", type=_fault, action="append", metavar="R:WHEEL:THETA:T",
                   help="a motor fault of a simulated robot, e.g. 2:right:0.6:20 (repeatable)")
    p.add_argument("--listen", action="append", metavar="ENDPOINT", help="zenoh endpoint to listen on")
    p.add_argument("--connect", action="append", metavar="ENDPOINT", help="zenoh endpoint to connect to")
    p.add_argument("--wait", type=float, default=30.0, metavar="S", help="how long to wait for the peers")
    p.add_argument("--out", metavar="FILE.json", help="write the result here (atomically)")
    # tests: end this process abruptly (no E-STOP, no goodbye) at mission time S, a crashed agent
    p.add_argument("--exit-at", type=float, metavar="S", help=argparse.SUPPRESS)
    p.set_defaults(func=_agent)
