"""The ``daftc`` command.

Each subcommand lives in its own module, which exposes
``register(subparsers) -> None``; it adds its parser and sets ``func`` (a
callable taking the parsed ``argparse.Namespace`` and returning an exit code)
with ``parser.set_defaults(func=...)``.  Add a module to :data:`COMMAND_MODULES`
to add a subcommand.  Errors from the :class:`~protocol.errors.DaftcError`
family are printed as one line and exit with status 2; nothing else is caught.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence
from typing import Any

from protocol.errors import DaftcError

#: modules that contribute subcommands, in the order ``daftc --help`` lists them
COMMAND_MODULES: tuple[str, ...] = (
    "protocol.cli",
    "sim_robot.cli",
    "host.cli_mission",
    "host.cli_config",
    "host.cli_check",
    "host.cli_calibrate",
    "host.cli_flash",
    "host.cli_keys",
    "host.cli_agent",
)

#: the module that registers each subcommand, so that ``daftc demo`` imports only host.cli_mission
#: (and what it needs), not every other subcommand's module: the protocol's schema tools, the key
#: store's cryptography, the checks' and the calibration's (about half a second of the demo's
#: start-up).  tests/cli/test_lazy_commands.py checks it against what the modules register.
COMMAND_OWNERS: dict[str, str] = {
    "protocol": "protocol.cli",
    "sim": "sim_robot.cli",
    "run": "host.cli_mission",
    "demo": "host.cli_mission",
    "replay": "host.cli_mission",
    "plot": "host.cli_mission",
    "config": "host.cli_config",
    "check": "host.cli_check",
    "calibrate": "host.cli_calibrate",
    "flash": "host.cli_flash",
    "keys": "host.cli_keys",
    "agent": "host.cli_agent",
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The whole ``daftc`` parser; with ``command`` (a key of :data:`COMMAND_OWNERS`), one whose
    only subcommands are those of the module that registers ``command`` (the same parsers)."""
    parser = argparse.ArgumentParser(
        prog="daftc",
        description="Distributed active fault-tolerant control for teams of differential-drive robots.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    modules = COMMAND_MODULES if command not in COMMAND_OWNERS else (COMMAND_OWNERS[command],)
    for name in modules:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:  # not written yet; everything else is a real error
                continue
            raise
        module.register(sub)
    return parser


def _writer_ahead(args_list: list[str]) -> Any:
    """``daftc demo`` always writes a run log (and its figures, unless --no-plots): its writer's
    process (host.runtime.runlog_process.WriterAhead) is started now, so that its interpreter and
    imports start alongside ours instead of after the handshake (the mission takes it, or starts
    its own if this one does not fit; it writes nothing until the mission names the file)."""
    if args_list[:1] != ["demo"] or any(a in ("-h", "--help") for a in args_list):
        return None
    from host.runtime.runlog_process import WriterAhead

    return WriterAhead(figures="--no-plots" not in args_list)


def main(argv: Sequence[str] | None = None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    ahead = _writer_ahead(args_list)
    try:
        return _main(args_list, ahead)
    finally:
        if ahead is not None:
            ahead.discard()  # unused (the start failed, or bad arguments): stopped, nothing written


def _main(args_list: list[str], ahead: Any) -> int:
    # a known subcommand first: only its module's parsers (anything else, e.g. --help: all of them)
    parser = build_parser(args_list[0] if args_list else None)
    args = parser.parse_args(args_list)
    args.writer_ahead = ahead
    try:
        return int(args.func(args) or 0)
    except DaftcError as exc:
        print(f"daftc {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"daftc {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # stdout piped into a reader that quit (| head): not an error of ours
        devnull = os.open(os.devnull, os.O_WRONLY)  # Python's own advice: no flush error at exit
        os.dup2(devnull, sys.stdout.fileno())
        return 141


if __name__ == "__main__":
    sys.exit(main())
