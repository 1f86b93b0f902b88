"""``daftc config check FILE``: validate a lab configuration without touching any hardware."""

from __future__ import annotations

import argparse

from host.config import load_lab_config


def _check(args: argparse.Namespace) -> int:
    cfg = load_lab_config(args.file)
    ctl = cfg.controller
    print(f"{args.file}: OK — {len(cfg.robots)} robots {list(cfg.robots)}, port {cfg.gateway.port} "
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
