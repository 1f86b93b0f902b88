"""``daftc config check FILE``: validate a lab configuration without touching any hardware."""

from __future__ import annotations

import argparse
import math

from host.config import load_lab_config


def duration_seconds(text: str) -> float:
    """argparse type of ``--duration``: a finite number of seconds > 0, as ``loop.duration_s``."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number of seconds > 0")
    return value


def _check(args: argparse.Namespace) -> int:
    cfg = load_lab_config(args.file)
    ctl = cfg.controller
    robots = f"{len(cfg.robots)} robot{'s' if len(cfg.robots) > 1 else ''} {list(cfg.robots)}"
    print(f"{args.file}: OK — {robots}, port {cfg.gateway.port} "
          f"@ {cfg.gateway.baudrate} baud, {1 / cfg.loop.period_s:g} Hz for {cfg.loop.duration_s:g} s, "
          f"trajectory {ctl.trajectory.kind}, estimator backend {ctl.estimator.backend}")
    return 0


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("config", help="check a lab configuration file",
                       description="Work with lab configuration files (see configs/lab4.yaml).")
    ps = p.add_subparsers(dest="config_command", metavar="ACTION")
    ps.required = True
    c = ps.add_parser("check", help="validate FILE; errors name the line and the key",
                      description="Validate a lab configuration; exit 2 with FILE:LINE: KEY: problem.")
    c.add_argument("file", metavar="FILE", help="the YAML file, e.g. configs/lab4.yaml")
    c.set_defaults(func=_check)
