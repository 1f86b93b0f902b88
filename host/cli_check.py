"""``daftc check``: the pre-mission checks (host/check/)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from host.check.config import FAMILIES
from host.check.run import CheckReport, run_checks
from host.config import LabConfig, load_lab_config


def print_report(report: CheckReport, stream: object = None) -> None:
    out = sys.stdout if stream is None else stream
    for res in report.results:
        print(res.line(), file=out)  # type: ignore[arg-type]
    n_bad = len(report.failed)
    verdict = "all checks passed" if report.ok else f"{n_bad} check(s) failed"
    print(f"daftc check: {verdict} ({', '.join(report.families)})", file=out)  # type: ignore[arg-type]


def key_file(cfg: LabConfig, config: str | None) -> Path | None:
    """The lab's auth.keys (issue 15), relative to the config file; None: no key file."""
    if not cfg.auth.keys:
        return None
    p = Path(cfg.auth.keys)
    return p if p.is_absolute() or config is None else Path(config).parent / p


def before_run(cfg: LabConfig, port: str, clock: str, skip: bool,
               keys: Path | None = None) -> dict[str, Any] | None:
    """``daftc run``'s pre-arm checks (``checks.before_run``): what the run log and summary.json
    record about them, or None when one failed (each failure printed on stderr: refused).
    ``keys``: the lab's key file (a keyed team is checked through the authenticated path)."""
    wanted = cfg.checks.before_run
    if skip:
        print("daftc run: warning: pre-arm checks skipped (--skip-checks)", file=sys.stderr)
        return {"ran": [], "skipped": True, "ok": None, "results": [],
                "text": "skipped (--skip-checks)"}
    if not wanted:
        return {"ran": [], "skipped": False, "ok": None, "results": [],
                "text": "none (checks.before_run is empty)"}
    print(f"daftc run: pre-arm checks: {', '.join(wanted)}")
    report = run_checks(cfg, port, wanted, clock=clock, raise_unreachable=True, key_file=keys)
    if not report.ok:
        for res in report.failed:
            print(f"daftc run: refused to start: {res.line()}", file=sys.stderr)
        print(f"daftc run: {len(report.failed)} pre-arm check(s) failed: not armed, nothing written "
              "(daftc check --config ... for the full checks; --skip-checks to arm anyway)", file=sys.stderr)
        return None
    return {"ran": list(report.families), "skipped": False, "ok": True,
            "results": [r.as_dict() for r in report.results], "text": f"passed: {','.join(report.families)}"}


def _families(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    bad = [n for n in names if n not in FAMILIES]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"unknown check(s) {bad}: use a comma-separated list of "
                                         f"{', '.join(FAMILIES)}")
    return names


def _check(args: argparse.Namespace) -> int:
    cfg = load_lab_config(args.config)
    if cfg.gateways and args.port:
        from host.errors import ConfigError

        raise ConfigError("gateways", f"--port {args.port} and a gateways: section: the gateways' ports "
                          "are in the lab file (drop --port)")
    port = args.port or cfg.gateway.port
    report = run_checks(cfg, port, args.only or FAMILIES, clock=args.clock,
                        key_file=key_file(cfg, args.config))
    print_report(report)
    if args.json:
        print(json.dumps(report.as_dict()))
    return 0 if report.ok else 1


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    c = sub.add_parser(
        "check",
        help="pre-mission checks of every robot (link, versions, battery, IMU, wheels, failsafe)",
        description="Check every robot of a lab configuration through the gateway before a mission: "
        "it answers (link quality, round-trip time), firmware versions match, battery above "
        "checks.min_battery_v, the IMU is alive with a small gyro bias and gravity on its axis, a short "
        "low-duty spin of each wheel moves its encoder and the gyro the right way (a swapped or reversed "
        "motor or encoder is named), and the failsafe stops it on command loss.  The wheels turn: "
        "lift the robots or give them room.  One line per robot and check, with the fix for a failure.  "
        "A keyed team (auth.keys) is driven through the authenticated radio and each robot's key is "
        "checked (auth); with a gateways: section each gateway is checked on its own port and channel.",
        epilog="exit status: 0 every check passed, 1 a check failed, 2 the configuration is bad.  "
        "Thresholds: the configuration's checks: section (host/check/config.py).",
    )
    c.add_argument("--config", required=True, metavar="FILE",
                   help="lab configuration, e.g. configs/lab4.yaml")
    c.add_argument("--port", metavar="URL", help="gateway port: /dev/ttyUSB0, a pty, socket://HOST:PORT or "
                   "sim://SCENARIO (overrides gateway.port)")
    c.add_argument("--clock", choices=("auto", "lockstep", "wall"), default="auto",
                   help="as daftc run: lockstep for sim://, wall otherwise")
    c.add_argument("--only", type=_families, metavar="LIST",
                   help=f"comma-separated subset of {','.join(FAMILIES)} (default: all)")
    c.add_argument("--json", action="store_true", help="also print the verdicts as one JSON object")
    c.set_defaults(func=_check)
