"""Load and check ``definition.yaml``: the one source of the wire protocol.

The result is a :class:`Definition`, a plain, immutable model that the Python
codec, the C++ generator and the documentation generator all read.  Loading
checks every rule the generators rely on (unique ids, sizes within the serial
and radio budgets, known types, enums and flag sets), so a bad definition
fails here with :class:`~protocol.errors.DefinitionError` naming the message
and field, never later in generated code.
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import yaml

from protocol.errors import DefinitionError

DEFINITION_PATH = Path(__file__).with_name("definition.yaml")

#: integer type name -> (struct code, size in bytes, min, max)
INT_TYPES: dict[str, tuple[str, int, int, int]] = {
    "u8": ("B", 1, 0, 0xFF),
    "u16": ("H", 2, 0, 0xFFFF),
    "u32": ("I", 4, 0, 0xFFFFFFFF),
    "i8": ("b", 1, -0x80, 0x7F),
    "i16": ("h", 2, -0x8000, 0x7FFF),
    "i32": ("i", 4, -0x80000000, 0x7FFFFFFF),
}
_BYTES_RE = re.compile(r"^bytes([1-9][0-9]?)$")
_NAME_RE = re.compile(r"^[a-z][a-z0-9_]*$")
_MSG_NAME_RE = re.compile(r"^[A-Z][A-Z0-9_]*$")
LEGS = ("serial", "radio")

#: bytes of the serial frame around the payload: version, msg_id, CRC-16
FRAME_OVERHEAD = 4


@dataclass(frozen=True)
class FieldDef:
    """One field of a message, in wire order."""

    name: str
    type: str
    size: int
    struct_code: str  # struct module code, e.g. "h" or "4s"
    lo: int | None  # inclusive bounds in raw units (None for bytesN)
    hi: int | None
    scale: float | None = None
    unit: str | None = None
    enum: str | None = None
    flags: str | None = None
    doc: str = ""

    @property
    def is_bytes(self) -> bool:
        return self.type.startswith("bytes")


@dataclass(frozen=True)
class MessageDef:
    """One message: id, legs, fields; sizes derived from the fields."""

    name: str
    id: int
    legs: tuple[str, ...]
    direction: str
    fields: tuple[FieldDef, ...]
    robot_field: bool = False
    frozen_prefix: int = 0
    doc: str = ""

    @property
    def payload_size(self) -> int:
        """Bytes of payload in a serial frame."""
        return sum(f.size for f in self.fields)

    @property
    def radio_fields(self) -> tuple[FieldDef, ...]:
        """Fields sent on the radio leg (``robot`` dropped when robot_field)."""
        return self.fields[1:] if self.robot_field else self.fields

    @property
    def radio_body_size(self) -> int:
        """Bytes of a radio body: msg_id + radio fields."""
        return 1 + sum(f.size for f in self.radio_fields)

    def struct_format(self, leg: str = "serial") -> str:
        fields = self.fields if leg == "serial" else self.radio_fields
        return "<" + "".join(f.struct_code for f in fields)


@dataclass(frozen=True)
class Definition:
    protocol_version: int
    framing: dict[str, Any]
    radio: dict[str, Any]
    enums: dict[str, dict[str, int]]
    flags: dict[str, dict[str, int]]
    messages: tuple[MessageDef, ...]
    schema_hash: int
    defaults: Defaults | None  # None when the definition has no ``defaults:`` (test fragments)
    by_name: dict[str, MessageDef] = field(default_factory=dict, compare=False)
    by_id: dict[int, MessageDef] = field(default_factory=dict, compare=False)

    @property
    def max_payload(self) -> int:
        return int(self.framing["max_payload"])

    @property
    def max_raw_frame(self) -> int:
        return self.max_payload + FRAME_OVERHEAD

    @property
    def max_encoded_frame(self) -> int:
        """COBS(raw) plus the delimiter: one overhead byte per 254 data bytes."""
        raw = self.max_raw_frame
        return raw + (raw + 253) // 254 + 1

    @property
    def radio_max_body(self) -> int:
        return int(self.radio["max_body"])


def _fail(where: str, what: str) -> DefinitionError:
    return DefinitionError(f"{DEFINITION_PATH.name}: {where}: {what}")


def _int(raw: dict[str, Any], key: str, where: str) -> int:
    value = raw.get(key)
    if not isinstance(value, int) or isinstance(value, bool):
        raise _fail(where, f"'{key}' must be an integer, got {value!r}")
    return value


def _field(raw: Any, where: str, enums: dict[str, Any], flags: dict[str, Any]) -> FieldDef:
    if not isinstance(raw, dict):
        raise _fail(where, "a field must be a mapping")
    name = raw.get("name")
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise _fail(where, f"bad field name {name!r}")
    where = f"{where}.{name}"
    unknown = set(raw) - {"name", "type", "min", "max", "scale", "unit", "enum", "flags", "doc"}
    if unknown:
        raise _fail(where, f"unknown keys {sorted(unknown)}")
    ftype = raw.get("type")
    if ftype in INT_TYPES:
        code, size, tlo, thi = INT_TYPES[ftype]
        lo = raw.get("min", tlo)
        hi = raw.get("max", thi)
        if not (isinstance(lo, int) and isinstance(hi, int) and tlo <= lo <= hi <= thi):
            raise _fail(where, f"min/max {lo!r}..{hi!r} must lie within {ftype}'s {tlo}..{thi}")
    elif isinstance(ftype, str) and _BYTES_RE.match(ftype):
        size = int(_BYTES_RE.match(ftype).group(1))  # type: ignore[union-attr]
        code, lo, hi = f"{size}s", None, None
        if any(k in raw for k in ("min", "max", "scale", "enum", "flags")):
            raise _fail(where, "bytesN fields take no min/max/scale/enum/flags")
    else:
        raise _fail(where, f"unknown type {ftype!r}")
    enum = raw.get("enum")
    if enum is not None and enum not in enums:
        raise _fail(where, f"unknown enum {enum!r}")
    flagset = raw.get("flags")
    if flagset is not None and flagset not in flags:
        raise _fail(where, f"unknown flag set {flagset!r}")
    scale = raw.get("scale")
    if scale is not None and not isinstance(scale, (int, float)):
        raise _fail(where, f"scale must be a number, got {scale!r}")
    return FieldDef(
        name=name,
        type=ftype,
        size=size,
        struct_code=code,
        lo=lo,
        hi=hi,
        scale=float(scale) if scale is not None else None,
        unit=raw.get("unit"),
        enum=enum,
        flags=flagset,
        doc=str(raw.get("doc", "")),
    )


def _named_ints(raw: Any, where: str, limit: int | None = None) -> dict[str, dict[str, int]]:
    out: dict[str, dict[str, int]] = {}
    if not isinstance(raw, dict):
        raise _fail(where, "must be a mapping")
    for group, members in raw.items():
        if not isinstance(members, dict) or not members:
            raise _fail(f"{where}.{group}", "must be a non-empty mapping")
        values: dict[str, int] = {}
        for key, value in members.items():
            if not _NAME_RE.match(str(key)) or not isinstance(value, int):
                raise _fail(f"{where}.{group}.{key}", "needs a lower-case name and an integer")
            if limit is not None and not 0 <= value < limit:
                raise _fail(f"{where}.{group}.{key}", f"bit {value} outside 0..{limit - 1}")
            if value in values.values():
                raise _fail(f"{where}.{group}.{key}", f"value {value} used twice")
            values[str(key)] = value
        out[str(group)] = values
    return out


def canonical_json(raw: dict[str, Any]) -> bytes:
    """The definition as canonical JSON: what the schema hash covers (everything but ``defaults``:
    build-time settings, not the wire format)."""
    covered = {k: v for k, v in raw.items() if k != "defaults"}
    return json.dumps(covered, sort_keys=True, separators=(",", ":")).encode()


@dataclass(frozen=True)
class Defaults:
    """The shared settings (``defaults:``): the firmware's build-time values, the host's CONFIG
    defaults and the emulator's, from this one place."""

    channel: int  # nRF24L01 channel 0..125
    data_rate: int  # DATA_RATE enum value
    tick_us: int  # gateway radio tick, us
    retries: int  # ARC wanted, 0..15 (the gateway may clamp it)
    retry_delay: int  # ARD code 0..15: (n + 1) * 250 us
    address_base: bytes  # 4 bytes; robot i's address is these then the byte i (TX_ADDR order)
    failsafe_ms: int  # robot: motors off after this long without a newer COMMAND
    max_robots: int  # robots one gateway schedules (its slot table)


_DEFAULT_RANGES = {
    "channel": (0, 125),
    "tick_us": (1000, 60000),
    "retries": (0, 15),
    "retry_delay": (0, 15),
    "failsafe_ms": (1, 60000),
    "max_robots": (1, 32),
}


def _defaults(raw: Any, enums: dict[str, dict[str, int]]) -> Defaults:
    if not isinstance(raw, dict):
        raise _fail("defaults", "must be a mapping")
    known = set(_DEFAULT_RANGES) | {"data_rate", "address_base"}
    extra = sorted(set(raw) - known)
    if extra:
        raise _fail("defaults", f"unknown keys {extra}")
    vals: dict[str, int] = {}
    for key, (lo, hi) in _DEFAULT_RANGES.items():
        v = _int(raw, key, "defaults")
        if not lo <= v <= hi:
            raise _fail(f"defaults.{key}", f"must lie in {lo}..{hi}, got {v}")
        vals[key] = v
    rate = raw.get("data_rate")
    rates = enums.get("data_rate", {})
    if rate not in rates:
        raise _fail("defaults.data_rate", f"must be one of {sorted(rates)}, got {rate!r}")
    base = raw.get("address_base")
    if not (isinstance(base, str) and base.isascii() and len(base) == 4):
        raise _fail("defaults.address_base", f"must be 4 ASCII characters, got {base!r}")
    return Defaults(data_rate=rates[rate], address_base=base.encode("ascii"), **vals)


def schema_hash_of(raw: dict[str, Any]) -> int:
    return int.from_bytes(hashlib.sha256(canonical_json(raw)).digest()[:4], "big")


def parse_definition(raw: Any) -> Definition:
    """Check a definition already read from YAML and build the model."""
    if not isinstance(raw, dict):
        raise _fail("top level", "must be a mapping")
    version = _int(raw, "protocol_version", "top level")
    if not 1 <= version <= 255:
        raise _fail("protocol_version", "must be 1..255")
    framing = raw.get("framing")
    radio = raw.get("radio")
    if not isinstance(framing, dict) or not isinstance(radio, dict):
        raise _fail("top level", "needs 'framing' and 'radio' mappings")
    max_payload = _int(framing, "max_payload", "framing")
    if not 1 <= max_payload <= 250:
        raise _fail("framing.max_payload", "must be 1..250")
    max_body = _int(radio, "max_body", "radio")
    if max_body + _int(radio, "auth_trailer", "radio") != _int(radio, "max_payload", "radio"):
        raise _fail("radio", "max_body + auth_trailer must equal max_payload")
    enums = _named_ints(raw.get("enums", {}), "enums")
    flags = _named_ints(raw.get("flags", {}), "flags", limit=32)
    msgs_raw = raw.get("messages")
    if not isinstance(msgs_raw, list) or not msgs_raw:
        raise _fail("messages", "must be a non-empty list")
    messages: list[MessageDef] = []
    for i, m in enumerate(msgs_raw):
        if not isinstance(m, dict):
            raise _fail(f"messages[{i}]", "must be a mapping")
        name = m.get("name")
        if not isinstance(name, str) or not _MSG_NAME_RE.match(name):
            raise _fail(f"messages[{i}]", f"bad message name {name!r}")
        mid = _int(m, "id", name)
        if not 1 <= mid <= 0xFF:
            raise _fail(name, f"id 0x{mid:X} outside 0x01..0xFF")
        legs = tuple(m.get("legs") or ())
        if not legs or any(leg not in LEGS for leg in legs):
            raise _fail(name, f"legs must be a non-empty subset of {LEGS}")
        fields_raw = m.get("fields")
        if not isinstance(fields_raw, list):
            raise _fail(name, "needs a list of fields")
        fields = tuple(_field(f, name, enums, flags) for f in fields_raw)
        names = [f.name for f in fields]
        if len(set(names)) != len(names):
            raise _fail(name, "field names must be unique")
        robot_field = bool(m.get("robot_field", False))
        if robot_field and (not fields or fields[0].name != "robot" or fields[0].type != "u8"):
            raise _fail(name, "robot_field needs a first field 'robot' of type u8")
        msg = MessageDef(
            name=name,
            id=mid,
            legs=legs,
            direction=str(m.get("direction", "")),
            fields=fields,
            robot_field=robot_field,
            frozen_prefix=int(m.get("frozen_prefix", 0)),
            doc=" ".join(str(m.get("doc", "")).split()),
        )
        if msg.payload_size > max_payload:
            raise _fail(name, f"payload {msg.payload_size} B exceeds framing.max_payload {max_payload}")
        if "radio" in legs and msg.radio_body_size > max_body:
            raise _fail(name, f"radio body {msg.radio_body_size} B exceeds radio.max_body {max_body}")
        messages.append(msg)
    ids = [m.id for m in messages]
    if len(set(ids)) != len(ids):
        raise _fail("messages", "message ids must be unique")
    if len({m.name for m in messages}) != len(messages):
        raise _fail("messages", "message names must be unique")
    d = Definition(
        protocol_version=version,
        framing=dict(framing),
        radio=dict(radio),
        enums=enums,
        flags=flags,
        messages=tuple(messages),
        schema_hash=schema_hash_of(raw),
        defaults=None if raw.get("defaults") is None else _defaults(raw["defaults"], enums),
    )
    d.by_name.update({m.name: m for m in messages})
    d.by_id.update({m.id: m for m in messages})
    return d


def load_definition_text(text: str) -> Definition:
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise DefinitionError(f"{DEFINITION_PATH.name}: not valid YAML: {exc}") from exc
    return parse_definition(raw)


@lru_cache(maxsize=1)
def load_definition() -> Definition:
    """The definition shipped with this package (cached)."""
    return load_definition_text(DEFINITION_PATH.read_text(encoding="utf-8"))


def describe_field(f: FieldDef, enum_name: str | None = None, flags_name: str | None = None) -> str:
    """One comment for ``f`` in generated code, the same in every language: its wire type, its
    range when narrower than the type's, scale and unit, the enum or flags type (named as the
    target language names it), then its doc."""
    parts = [f.type]
    if not f.is_bytes:
        _, _, tlo, thi = INT_TYPES[f.type]
        if (f.lo, f.hi) != (tlo, thi):
            parts.append(f"range {f.lo}..{f.hi}")
    if f.scale is not None:
        parts.append(f"x {f.scale!r} {f.unit or ''}".rstrip())
    elif f.unit:
        parts.append(f.unit)
    if enum_name:
        parts.append(f"enum {enum_name}")
    if flags_name:
        parts.append(f"flags {flags_name}")
    text = ", ".join(parts)
    return f"{text}; {f.doc}" if f.doc else text
