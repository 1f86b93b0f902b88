"""``daftc keys``: per-robot radio keys (host/keys.py; docs/security.md)."""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path

from host import keys
from host.link.errors import KeyFileError


def _robots(text: str) -> list[int]:
    """``1,2,5-7`` -> [1, 2, 5, 6, 7]."""
    out: list[int] = []
    try:
        for part in text.split(","):
            lo, _, hi = part.strip().partition("-")
            out.extend(range(int(lo), int(hi or lo) + 1))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: robots are ids and ranges, e.g. 1,2,5-7") from None
    return out


def _key_file(args: argparse.Namespace) -> Path:
    if args.file:
        return Path(args.file)
    if args.config:
        from host.config import load_lab_config

        cfg = load_lab_config(args.config)
        if not cfg.auth.keys:
            raise KeyFileError(f"{args.config}: auth.keys names no key file (set it, or give --file)")
        return (Path(args.config).parent / cfg.auth.keys) if not Path(cfg.auth.keys).is_absolute() \
            else Path(cfg.auth.keys)
    raise KeyFileError("give the key file: --file FILE, or --config LAB.yaml (its auth.keys)")


def _generate(args: argparse.Namespace) -> int:
    path = _key_file(args)
    team = keys.generate(path, args.robots, force=args.force)
    print(f"daftc keys: {len(team)} keys for robots {', '.join(map(str, team))} written to {path} "
          "(mode 0600); next: daftc keys eeprom --robot N --port PORT for each robot")
    return 0


def _rotate(args: argparse.Namespace) -> int:
    path = _key_file(args)
    team = keys.rotate(path, args.robots)
    print(f"daftc keys: new keys for robots {', '.join(map(str, team))} in {path}; write each "
          "robot's EEPROM again (daftc keys eeprom)")
    return 0


def _list(args: argparse.Namespace) -> int:
    path = _key_file(args)
    for robot, entry in sorted(keys.read_key_file(path).items()):
        made = "EEPROM image made" if entry.eeprom_image_made else "EEPROM image not made yet"
        print(f"robot {robot:2d}  check value {keys.key_check_value(entry.key).hex()}  {made}")
    return 0


def _radio_id(args: argparse.Namespace) -> int | None:
    """The robot's id byte: --radio-id, else its radio id in the lab's gateways: (--config), else
    None (its team id)."""
    if args.radio_id is not None:
        return int(args.radio_id)
    if not args.config:
        return None
    from host.config import load_lab_config

    for entry in load_lab_config(args.config).gateways:
        if args.robot in entry.robots:
            return entry.radio_id(args.robot)
    return None


def _eeprom(args: argparse.Namespace) -> int:
    path = _key_file(args)
    out = Path(args.out) if args.out else path.with_name(f"robot{args.robot}.eeprom.hex")
    radio = _radio_id(args)
    image = keys.write_eeprom_image(path, args.robot, out, rotate_key=args.rotate, radio_id=radio)
    cmd = keys.avrdude_command(image, args.port, args.baud)
    as_id = "" if radio is None or radio == args.robot else f" as radio id {radio}"
    print(f"daftc keys: robot {args.robot}'s EEPROM image{as_id} (id, key, check value, counters) written "
          f"to {image} (mode 0600; it holds the key: delete it once written). Write it with:")
    print(shlex.join(cmd))
    return 0


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "keys",
        help="per-robot radio keys: generate, rotate, list, write a robot's EEPROM image",
        description="Per-robot AES-128 keys for the authenticated radio (docs/security.md).  The key "
        "file is JSON, mode 0600, written atomically; the lab config names it in auth.keys.  A key "
        "is never printed: 'daftc keys list' shows each key's check value (the same 3 bytes the robot keeps "
        "in EEPROM).",
    )
    verbs = p.add_subparsers(dest="verb", metavar="VERB")
    verbs.required = True

    def common(q: argparse.ArgumentParser) -> None:
        q.add_argument("--file", metavar="FILE", help="the key file")
        q.add_argument("--config", metavar="LAB.yaml",
                       help="take the key file from the lab config's auth.keys")

    g = verbs.add_parser("generate", help="a new key file, one fresh key per robot")
    common(g)
    g.add_argument("--robots", type=_robots, required=True, metavar="LIST", help="e.g. 1,2,3,4 or 1-4")
    g.add_argument("--force", action="store_true", help="replace an existing key file (every robot "
                   "then needs its EEPROM written again)")
    g.set_defaults(func=_generate)
    r = verbs.add_parser("rotate", help="new keys for some robots (added when absent)")
    common(r)
    r.add_argument("--robots", type=_robots, required=True, metavar="LIST")
    r.set_defaults(func=_rotate)
    li = verbs.add_parser("list", help="the robots in the key file and their keys' check values")
    common(li)
    li.set_defaults(func=_list)
    e = verbs.add_parser("eeprom", help="write a robot's EEPROM image and print the avrdude command")
    common(e)
    e.add_argument("--robot", type=int, required=True, metavar="N")
    e.add_argument("--port", default="/dev/ttyUSB0", metavar="PORT", help="for the printed command")
    e.add_argument("--baud", type=int, default=keys.DEFAULT_BAUD, help="the bootloader's baud rate")
    e.add_argument("--out", metavar="FILE", help="the image file (default: robotN.eeprom.hex beside "
                   "the key file)")
    e.add_argument("--rotate", action="store_true", help="a new key first (needed when this robot's "
                   "image was made before)")
    e.add_argument("--radio-id", type=int, metavar="ID", help="the id byte it answers to on its gateway "
                   "(default: its radio id in the lab's gateways: with --config, else the robot's id)")
    e.set_defaults(func=_eeprom)
