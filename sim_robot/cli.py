"""daftc sim: serve an emulated gateway and robot team on a pty or a TCP socket.

    daftc sim --scenario partial_fault                 # lockstep, on a new pty
    daftc sim --scenario my.yaml --realtime --port socket://127.0.0.1:5760

Prints the endpoint (the pty's path or the socket URL) on stdout, then a one-line live
status on stderr, and serves until interrupted (or, with --exit-at-end, until the
scenario's duration has been simulated).  The status line:

    t=   12.34s rx=2470 bad=0 cmd=1976 r1:D(+1.20,+0.35,+0.10) loss=2% r2:F(...) ...

t= the simulated time; rx= frames received from the host, bad= of them damaged;
cmd= COMMANDs applied; then per robot rN:FLAG(x m, y m, heading rad) and the share
of radio exchanges lost.  FLAG is what the robot's firmware is doing:
  D  driving: its last COMMAND (with enable) is being applied to the motors
  F  failsafe: no accepted COMMAND for failsafe_ms (100 ms), motors off (latched
     at boot, until a COMMAND with enable)
  E  E-STOP latched: motors off until a COMMAND with enable re-arms it
  -  idle: motors off (the COMMAND said so, or it expired)
"""

from __future__ import annotations

import argparse
import signal
import sys
from typing import Any

from sim_robot.endpoints import open_stream_endpoint, parse_port
from sim_robot.scenario import builtin_scenarios, load_scenario
from sim_robot.server import serve


def register(subparsers: Any) -> None:
    """Add the ``sim`` subcommand to the ``daftc`` parser."""
    p = subparsers.add_parser(
        "sim",
        help="serve an emulated gateway and robot team (physics, faults, sensors, radio)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--scenario",
        required=True,
        metavar="FILE|NAME",
        help=f"a scenario YAML file, or a shipped scenario: {', '.join(builtin_scenarios())}",
    )
    p.add_argument(
        "--realtime",
        action="store_true",
        help="run on the monotonic wall clock (one tick per tick_ms of real time) instead of "
        "lockstep, where a tick runs when the host has sent a COMMAND for every team robot",
    )
    p.add_argument(
        "--port",
        default="pty",
        metavar="pty|socket://HOST:PORT",
        help="where the host connects: a new pseudo-terminal (default; its path is printed) or a "
        "TCP server (PORT 0 picks a free port)",
    )
    p.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    p.add_argument("--gateway", type=int, default=None, metavar="K",
                   help="serve gateway K of a multi-gateway scenario (sim_robot/scenarios/multi/, e.g. "
                   "four_gateways; one daftc sim per gateway, each on its own --port)")
    p.add_argument(
        "--exit-at-end",
        action="store_true",
        help="stop once the scenario's duration has been simulated (default: serve until interrupted)",
    )
    p.add_argument("--quiet", action="store_true", help="no live status line")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    policy = "explicit" if args.realtime else "host"
    if args.gateway is None:
        scenario = load_scenario(args.scenario)
        gateway = scenario.gateway(policy=policy, seed=args.seed)
    else:  # one gateway of several (sim_robot/multi.py)
        from sim_robot.multi import load_multi, part_gateway

        multi = load_multi(args.scenario)
        gateway = part_gateway(multi, args.gateway, args.seed, policy)
        scenario = multi.parts[args.gateway].scenario
    endpoint = open_stream_endpoint(parse_port(args.port))
    clock = "real time" if args.realtime else "lockstep (ticks driven by the host's COMMANDs)"
    print(f"daftc sim: {scenario.name} on {endpoint.describe()} ({clock})", flush=True)
    stopping = False

    def stop_now(signum: int, frame: object) -> None:
        nonlocal stopping
        stopping = True

    previous = signal.signal(signal.SIGTERM, stop_now)
    interactive = sys.stderr.isatty()

    def status(line: str) -> None:
        if interactive:
            sys.stderr.write("\r" + line[:200] + "\x1b[K")
        else:
            sys.stderr.write(line + "\n")
        sys.stderr.flush()

    try:
        serve(
            gateway,
            endpoint,
            realtime=args.realtime,
            stop=lambda: stopping,
            until_s=scenario.duration if args.exit_at_end else None,
            on_status=None if args.quiet else status,
            status_interval=0.5 if interactive else 5.0,
        )
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)
        endpoint.close()
        if interactive and not args.quiet:
            sys.stderr.write("\n")
    print(f"daftc sim: stopped at t = {gateway.now_us / 1e6:.2f} s; {gateway.status_line()}", flush=True)
    return 0
