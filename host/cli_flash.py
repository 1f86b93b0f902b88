"""``daftc flash gateway|robot --port PORT [--id N]``: build, flash, set the robot id, verify."""

from __future__ import annotations

import argparse

from host.flash import DEFAULT_BAUD, ROBOT_ID_MAX, TARGETS, Step, execute, plan_flash


def _flash(args: argparse.Namespace) -> int:
    plan = plan_flash(args.target, args.port, args.id, args.baud, build=not args.no_build)
    if args.dry_run:
        for step in plan.steps:
            print(f"# {step.what}")
            print(step.shell())
        return 0
    if plan.target == "robot" and plan.robot_id is None:
        print("daftc flash: no --id: the robot keeps the id in its EEPROM byte 0 "
              "(or its built-in ROBOT_ID if that byte holds none)")

    def show(step: Step) -> None:
        print(f"daftc flash: {step.what}: {step.shell()}", flush=True)

    execute(plan, on_step=show)
    ident = f", robot id {plan.robot_id}" if plan.robot_id is not None else ""
    print(f"daftc flash: {plan.target} on {plan.port} flashed and verified{ident}")
    return 0


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "flash",
        help="build and flash the gateway or a robot with avrdude, set its id, verify",
        description="Build the firmware if needed (make -C firmware TARGET), write it with avrdude "
        "through the board's Arduino bootloader, write the robot id into EEPROM byte 0 (robot, with "
        "--id), and read both back to verify.  Failures name the usual causes: a wrong port, no "
        "bootloader answering, an old bootloader's baud rate (57600).",
    )
    p.add_argument("target", choices=TARGETS, help="which firmware: the USB gateway or a robot")
    p.add_argument("--port", required=True, metavar="PORT", help="the board's serial port, e.g. /dev/ttyUSB0")
    p.add_argument("--id", type=int, metavar="N",
                   help=f"robot only: the robot id 0..{ROBOT_ID_MAX} written into EEPROM byte 0 "
                   "(the radio address's last byte; the lab config's robots[].id)")
    p.add_argument("--baud", type=int, default=DEFAULT_BAUD,
                   help=f"the bootloader's baud rate (default {DEFAULT_BAUD}; 57600 for an older Nano)")
    p.add_argument("--dry-run", action="store_true", help="print the commands, run nothing")
    p.add_argument("--no-build", action="store_true", help="flash firmware/build/TARGET.hex as it is")
    p.set_defaults(func=_flash)
