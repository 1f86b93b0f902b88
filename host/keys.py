"""Per-robot radio keys: the key file, the robot's EEPROM image, the host's counter state.

``daftc keys`` (host/cli_keys.py) is the command; docs/security.md is the why.

The key file (JSON, mode 0600, written atomically; the lab config's ``auth.keys`` names it)::

    {"format": "daftc-keys", "version": 1,
     "robots": {"3": {"key": "<32 hex digits>", "eeprom_image_made": false}, ...}}

Rules: a key file whose mode lets the group or others read or write it is refused (chmod 600);
a robot the team needs but the file lacks is an error naming the robot; a malformed entry is an
error naming the file and the robot.  No message, ``repr`` or log line ever holds a key: keys
are :class:`host.link.auth.RobotKey` objects as soon as they are read.

The robot's EEPROM (firmware/src/logic/auth.h, firmware/README.md)::

    byte 0        robot id
    bytes 1..16   the key
    bytes 17..19  key check value: AES-128(key, 16 zero bytes)[0:3]
    bytes 20..31  reserved (0xFF)
    bytes 32..79  8 counter-reservation slots of 6 bytes (S:u32 LE + crc16 LE); slot 0 = S 0

The image resets the robot's counters, so writing the same key twice would let a recording of
the first period be replayed: an image is made once per key (``eeprom_image_made``), and
``daftc keys eeprom`` for a robot whose image was made already needs ``--rotate`` (a new key).
The image file holds the key, so it is written mode 0600 and the printed avrdude command names
the file, never the key bytes.
"""

from __future__ import annotations

import contextlib
import json
import os
import stat
import struct
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from cryptography.hazmat.primitives.ciphers import Cipher, algorithms, modes

from host.link.auth import KEY_SIZE, LinkState, RobotKey
from host.link.errors import AuthError, KeyFileError
from protocol.framing import crc16

FORMAT = "daftc-keys"
VERSION = 1
ROBOT_MAX = 31
EEPROM_KEY = 1
EEPROM_KCV = 17
KCV_SIZE = 3
EEPROM_SLOTS = 32
SLOT_COUNT = 8
SLOT_SIZE = 6
EEPROM_IMAGE_SIZE = EEPROM_SLOTS + SLOT_COUNT * SLOT_SIZE  # 80 bytes
PART = "m328p"
PROGRAMMER = "arduino"
DEFAULT_BAUD = 115200


@dataclass(frozen=True)
class KeyEntry:
    """One robot's entry of the key file (the key itself hidden in a RobotKey)."""

    key: RobotKey
    eeprom_image_made: bool = False


def key_check_value(key: RobotKey) -> bytes:
    """AES-128(key, 16 zero bytes)[0:3], the key's public fingerprint (also in the EEPROM)."""
    enc = Cipher(algorithms.AES(key.secret()), modes.ECB()).encryptor()
    return (enc.update(bytes(16)) + enc.finalize())[:KCV_SIZE]


def _write_private(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically with mode 0600: a temporary file beside it (created
    0600, never wider), synced, then ``os.replace``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o600)  # whatever the umask did
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _check_mode(path: Path) -> None:
    try:
        st = path.stat()
    except FileNotFoundError as exc:
        raise KeyFileError(f"{path}: no such key file (make one: daftc keys generate --robots ... "
                           f"--file {path})") from exc
    except OSError as exc:
        raise KeyFileError(f"{path}: cannot read the key file: {exc.strerror or exc}") from exc
    if not stat.S_ISREG(st.st_mode):
        raise KeyFileError(f"{path}: not a regular file")
    loose = stat.S_IMODE(st.st_mode) & 0o077
    if loose:
        raise KeyFileError(f"{path}: mode {stat.S_IMODE(st.st_mode):04o} lets others read or change "
                           f"the robots' keys; refused (chmod 600 {path})")


def read_key_file(path: str | Path) -> dict[int, KeyEntry]:
    """Every robot's entry of the key file at ``path``; raises :class:`KeyFileError`."""
    p = Path(path)
    _check_mode(p)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        # the decoder's message quotes no document text, only positions
        where = f" (line {exc.lineno})" if isinstance(exc, json.JSONDecodeError) else ""
        # `from None`: a JSONDecodeError carries the whole document (the keys) in .doc
        raise KeyFileError(f"{p}: not a daftc key file{where}: write it with daftc keys generate") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise KeyFileError(f"{p}: not a daftc key file (no \"format\": \"{FORMAT}\")")
    if data.get("version") != VERSION:
        raise KeyFileError(f"{p}: key file version {data.get('version')!r}, this daftc reads {VERSION}")
    robots = data.get("robots")
    if not isinstance(robots, dict):
        raise KeyFileError(f"{p}: \"robots\" must map robot ids to entries")
    out: dict[int, KeyEntry] = {}
    for name, entry in robots.items():
        if not (isinstance(name, str) and name.isdigit() and 0 <= int(name) <= ROBOT_MAX):
            raise KeyFileError(f"{p}: robot id {name!r} is not 0..{ROBOT_MAX}")
        robot = int(name)
        hexkey = entry.get("key") if isinstance(entry, dict) else None
        try:
            raw = bytes.fromhex(hexkey) if isinstance(hexkey, str) else b""
        except ValueError:
            raw = b""
        if len(raw) != KEY_SIZE:
            raise KeyFileError(f"{p}: robot {robot}: the key must be {2 * KEY_SIZE} hex digits")
        made = entry.get("eeprom_image_made", False)
        if not isinstance(made, bool):
            raise KeyFileError(f"{p}: robot {robot}: eeprom_image_made must be true or false")
        out[robot] = KeyEntry(RobotKey(robot, raw), made)
    return out


def write_key_file(path: str | Path, entries: Mapping[int, KeyEntry]) -> None:
    """Write the key file atomically, mode 0600."""
    doc = {"format": FORMAT, "version": VERSION,
           "robots": {str(r): {"key": e.key.secret().hex(), "eeprom_image_made": e.eeprom_image_made}
                      for r, e in sorted(entries.items())}}
    _write_private(Path(path), (json.dumps(doc, indent=2) + "\n").encode())


def _check_robots(robots: Iterable[int]) -> list[int]:
    out = sorted(set(robots))
    if not out:
        raise AuthError("no robots given")
    for r in out:
        if not 0 <= r <= ROBOT_MAX:
            raise AuthError(f"robot {r}: ids are 0..{ROBOT_MAX}")
    return out


def generate(path: str | Path, robots: Iterable[int], *, force: bool = False,
             random_bytes: Callable[[int], bytes] = os.urandom) -> list[int]:
    """A new key file with a fresh key per robot; an existing file is replaced only with
    ``force`` (every robot then needs its new EEPROM image).  Returns the robots."""
    p = Path(path)
    team = _check_robots(robots)
    if p.exists() and not force:
        raise KeyFileError(f"{p}: exists; add robots with daftc keys rotate, or replace every key "
                           "with --force")
    write_key_file(p, {r: KeyEntry(RobotKey(r, random_bytes(KEY_SIZE))) for r in team})
    if state_path(p).exists():
        state_path(p).unlink()  # new keys: every counter starts again
    return team


def rotate(path: str | Path, robots: Iterable[int], *,
           random_bytes: Callable[[int], bytes] = os.urandom) -> list[int]:
    """A new key for each robot given (added when absent); the others keep theirs."""
    entries = read_key_file(path)
    team = _check_robots(robots)
    for r in team:
        entries[r] = KeyEntry(RobotKey(r, random_bytes(KEY_SIZE)))
    write_key_file(path, entries)
    forget_state(path, team)
    return team


def team_keys(path: str | Path, robots: Iterable[int]) -> dict[int, RobotKey]:
    """The keys of the team's robots; a robot without one is an error naming it."""
    entries = read_key_file(path)
    missing = [r for r in robots if r not in entries]
    if missing:
        names = ", ".join(str(r) for r in missing)
        raise KeyFileError(f"{path}: no key for robot {names} (daftc keys rotate --robots {names} "
                           f"--file {path}, then write its EEPROM)")
    return {r: entries[r].key for r in robots}


def eeprom_image(robot: int, key: RobotKey) -> bytes:
    """The robot's first 80 EEPROM bytes: id, key, key check value, reservation slot 0 = 0."""
    if not 0 <= robot <= ROBOT_MAX:
        raise AuthError(f"robot {robot}: ids are 0..{ROBOT_MAX}")
    img = bytearray(b"\xff" * EEPROM_IMAGE_SIZE)
    img[0] = robot
    img[EEPROM_KEY:EEPROM_KEY + KEY_SIZE] = key.secret()
    img[EEPROM_KCV:EEPROM_KCV + KCV_SIZE] = key_check_value(key)
    img[EEPROM_SLOTS:EEPROM_SLOTS + SLOT_SIZE] = slot(0)
    return bytes(img)


def slot(reservation: int) -> bytes:
    """One reservation slot: S u32 LE + crc16 of those 4 bytes, LE (auth.h auth_slot_encode)."""
    s = struct.pack("<I", reservation)
    return s + struct.pack("<H", crc16(s))


def intel_hex(data: bytes, address: int = 0) -> str:
    """``data`` as Intel HEX records of 16 bytes, then the end record."""
    lines = []
    for off in range(0, len(data), 16):
        chunk = data[off:off + 16]
        a = address + off
        rec = bytes([len(chunk), (a >> 8) & 0xFF, a & 0xFF, 0]) + chunk
        lines.append(":" + rec.hex().upper() + f"{(-sum(rec)) & 0xFF:02X}")
    lines.append(":00000001FF")
    return "\n".join(lines) + "\n"


def write_eeprom_image(key_path: str | Path, robot: int, out: str | Path, *,
                       rotate_key: bool = False,
                       random_bytes: Callable[[int], bytes] = os.urandom,
                       radio_id: int | None = None) -> Path:
    """Write robot's EEPROM image (Intel HEX, mode 0600) to ``out`` and mark its key used.  A key
    whose image was made already is refused unless ``rotate_key`` (a new key first).
    ``radio_id``: the id byte the robot answers to on its gateway when it differs from its team id
    (several gateways, the lab file's ``gateways[].radio_ids``): the robot's tags cover that id."""
    entries = read_key_file(key_path)
    if robot not in entries and not rotate_key:
        raise KeyFileError(f"{key_path}: no key for robot {robot} (add --rotate to make one)")
    if robot in entries and entries[robot].eeprom_image_made and not rotate_key:
        raise AuthError(f"robot {robot}: its EEPROM image was made already; writing the same key "
                        "again resets its counters and would let recorded commands be replayed: "
                        "add --rotate for a new key")
    if rotate_key:
        entries[robot] = KeyEntry(RobotKey(robot, random_bytes(KEY_SIZE)))
        forget_state(key_path, [robot])
    image = eeprom_image(robot if radio_id is None else radio_id, entries[robot].key)
    o = Path(out)
    _write_private(o, intel_hex(image).encode())
    entries[robot] = KeyEntry(entries[robot].key, True)
    write_key_file(key_path, entries)
    return o


def avrdude_command(image: str | Path, port: str, baud: int = DEFAULT_BAUD) -> list[str]:
    """The avrdude command that writes and verifies the image in the robot's EEPROM."""
    return ["avrdude", "-p", PART, "-c", PROGRAMMER, "-P", port, "-b", str(baud),
            "-U", f"eeprom:w:{image}:i", "-U", f"eeprom:v:{image}:i"]


# ---- the host's counter state across its own restarts (no key in it) -------------------------

def state_path(key_path: str | Path) -> Path:
    """Where the host keeps its counter reservations: beside the key file."""
    p = Path(key_path)
    return p.with_name(p.name + ".counters")


def save_state(key_path: str | Path, state: Mapping[int, LinkState]) -> None:
    doc = {"format": "daftc-counters", "version": 1,
           "robots": {str(r): {"tx_reserved": s.tx_reserved, "rx_next": s.rx_next}
                      for r, s in sorted(state.items())}}
    _write_private(state_path(key_path), (json.dumps(doc, indent=2) + "\n").encode())


def load_state(key_path: str | Path) -> dict[int, LinkState]:
    """The saved reservations, or {} when there are none yet (a new key file)."""
    p = state_path(key_path)
    if not p.exists():
        return {}
    _check_mode(p)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
        return {int(r): LinkState(int(s["tx_reserved"]), int(s["rx_next"]))
                for r, s in doc["robots"].items()}
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise KeyFileError(f"{p}: damaged counter state; the robots will refuse counters below "
                           "what they saw: delete it only together with new keys") from exc


def forget_state(key_path: str | Path, robots: Iterable[int]) -> None:
    """Drop the saved counters of robots that got a new key (theirs start again at 0)."""
    state = load_state(key_path)
    left = {r: s for r, s in state.items() if r not in set(robots)}
    if left != state:
        save_state(key_path, left)
