"""Generate ``protocol/messages.py`` (typed message classes) from the definition.

Run ``python -m protocol.gen_python`` to rewrite it, or ``--check`` to exit 1
when the committed file is stale (the tests do this).
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from pathlib import Path

from protocol.generated import write_or_check
from protocol.schema import INT_TYPES, Definition, FieldDef, MessageDef, describe_field, load_definition

OUTPUT = Path(__file__).with_name("messages.py")


def class_name(name: str) -> str:
    """``LINK_STATS`` -> ``LinkStats``; also for enum and flag group names."""
    return "".join(part.capitalize() for part in name.lower().split("_"))


def _check_lines(msg: MessageDef, f: FieldDef) -> list[str]:
    if f.is_bytes:
        return [
            f"        v = self.{f.name}",
            f"        if v.__class__ is not bytes or len(v) != {f.size}:",
            f"            _bad_bytes({msg.name!r}, {f.name!r}, v, {f.size})",
        ]
    lines = [
        f"        v = self.{f.name}",
        f"        if v.__class__ is not int or not {f.lo} <= v <= {f.hi}:",
        f"            _bad_int({msg.name!r}, {f.name!r}, v, {f.lo}, {f.hi})",
    ]
    if f.enum:
        lines += [
            f"        if v not in _{f.enum.upper()}_VALUES:",
            f"            _bad_enum({msg.name!r}, {f.name!r}, v, {f.enum!r})",
        ]
    if f.flags:
        lines += [
            f"        if v & ~_{f.flags.upper()}_MASK:",
            f"            _bad_flags({msg.name!r}, {f.name!r}, v, {f.flags!r}, _{f.flags.upper()}_MASK)",
        ]
    return lines


def _py_type(f: FieldDef) -> str:
    return "bytes" if f.is_bytes else "int"


def _field_comment(f: FieldDef) -> str:
    return describe_field(f, class_name(f.enum) if f.enum else None, class_name(f.flags) if f.flags else None)


def _call(head: str, args: list[str]) -> list[str]:
    """``head`` + one argument per line + ``)``, indented like ``head``."""
    indent = " " * (len(head) - len(head.lstrip()))
    return [head, *[f"{indent}    {a}," for a in args], f"{indent})"]


def _wire_checks(msg: MessageDef, f: FieldDef) -> list[str]:
    """Checks a decoded value needs beyond what its struct type already guarantees."""
    if f.is_bytes:
        return []
    if f.enum:
        return [f"    if {f.name} not in _{f.enum.upper()}_VALUES:",
                f"        _bad_enum({msg.name!r}, {f.name!r}, {f.name}, {f.enum!r})"]
    if f.flags:
        mask = f"_{f.flags.upper()}_MASK"
        return [f"    if {f.name} & ~{mask}:",
                f"        _bad_flags({msg.name!r}, {f.name!r}, {f.name}, {f.flags!r}, {mask})"]
    _, _, tlo, thi = INT_TYPES[f.type]
    if (f.lo, f.hi) == (tlo, thi):
        return []
    return [f"    if not {f.lo} <= {f.name} <= {f.hi}:",
            f"        _bad_int({msg.name!r}, {f.name!r}, {f.name}, {f.lo}, {f.hi})"]


def _decoders(defn: Definition) -> list[str]:
    """Fast decoders: unpack, check only what the wire type cannot guarantee, fill the slots.

    Filling the slots through their descriptors skips the frozen dataclass's
    per-field ``object.__setattr__``; the result equals ``cls(**fields)``.
    """
    out: list[str] = ["", "", "_new = object.__new__"]
    for msg in defn.messages:
        cls = class_name(msg.name)
        lower = msg.name.lower()
        names = [f.name for f in msg.fields]
        out += [
            "",
            f"_SET_{msg.name} = tuple({cls}.__dict__[n].__set__ for n in {tuple(names)!r})",
            "",
            "",
            f"def decode_{lower}(data: bytes) -> {cls}:",
            f'    """{msg.name} from its {msg.payload_size}-byte serial payload (exact size)."""',
            f"    ({', '.join(names)},) = {cls}.STRUCT.unpack(data)",
        ]
        for f in msg.fields:
            out += _wire_checks(msg, f)
        out += [f"    m = _new({cls})", f"    s = _SET_{msg.name}"]
        out += [f"    s[{i}](m, {n})" for i, n in enumerate(names)]
        out.append("    return m")
    out += ["", "", "#: message id -> fast decoder of its serial payload", "PAYLOAD_DECODERS = {"]
    out += [f"    0x{m.id:02X}: decode_{m.name.lower()}," for m in defn.messages]
    out.append("}")
    return out


def _defaults_lines(defn: Definition) -> list[str]:
    d = defn.defaults
    if d is None:
        return []
    return [
        "",
        "# The shared settings (definition.yaml `defaults:`): firmware build defaults, host CONFIG defaults.",
        f"DEFAULT_CHANNEL = {d.channel}",
        f"DEFAULT_DATA_RATE = {d.data_rate}",
        f"DEFAULT_TICK_US = {d.tick_us}",
        f"DEFAULT_RETRIES = {d.retries}",
        f"DEFAULT_RETRY_DELAY = {d.retry_delay}",
        f"DEFAULT_ADDRESS_BASE = {d.address_base!r}",
        f"DEFAULT_FAILSAFE_MS = {d.failsafe_ms}",
        f"MAX_ROBOTS = {d.max_robots}",
    ]


def render(defn: Definition) -> str:
    out: list[str] = [
        '"""Message classes of the daftc wire protocol.',
        "",
        "GENERATED by protocol/gen_python.py from protocol/definition.yaml: do not edit.",
        "Each class validates its fields at construction and raises a",
        "protocol.errors.ValidationError subclass naming the message, field and bound.",
        '"""',
        "",
        "from __future__ import annotations",
        "",
        "import struct",
        "from dataclasses import dataclass",
        "from enum import IntEnum, IntFlag",
        "from typing import ClassVar, NoReturn",
        "",
        "from protocol.errors import EnumValueError, FieldRangeError, FieldTypeError, FlagBitsError",
        "",
        f"PROTOCOL_VERSION = {defn.protocol_version}",
        f"SCHEMA_HASH = 0x{defn.schema_hash:08X}",
        f"MAX_PAYLOAD = {defn.max_payload}",
        f"MAX_RAW_FRAME = {defn.max_raw_frame}",
        f"MAX_ENCODED_FRAME = {defn.max_encoded_frame}",
        f"RADIO_MAX_PAYLOAD = {defn.radio['max_payload']}",
        f"RADIO_MAX_BODY = {defn.radio_max_body}",
        f"RADIO_AUTH_TRAILER = {defn.radio['auth_trailer']}",
        *_defaults_lines(defn),
        "",
    ]
    for group, members in defn.enums.items():
        out += ["", f"class {class_name(group)}(IntEnum):"]
        out += [f"    {k.upper()} = {v}" for k, v in members.items()]
        values = ", ".join(str(v) for v in sorted(members.values()))
        out += ["", f"_{group.upper()}_VALUES = frozenset(({values},))"]
    for group, bits in defn.flags.items():
        out += ["", f"class {class_name(group)}(IntFlag):"]
        out += [f"    {k.upper()} = 1 << {v}" for k, v in bits.items()]
        mask = sum(1 << v for v in bits.values())
        out += ["", f"_{group.upper()}_MASK = 0x{mask:X}"]
    out += [
        "",
        "",
        "def _bad_int(msg: str, name: str, v: object, lo: int, hi: int) -> None:",
        "    if not isinstance(v, int) or isinstance(v, bool):",
        '        raise FieldTypeError(msg, name, v, f"must be an int, got {type(v).__name__}")',
        "    if not lo <= v <= hi:",
        "        raise FieldRangeError(msg, name, v, lo, hi)",
        "",
        "",
        "def _bad_bytes(msg: str, name: str, v: object, size: int) -> NoReturn:",
        '    raise FieldTypeError(msg, name, v, f"must be bytes of length {size}")',
        "",
        "",
        "def _bad_enum(msg: str, name: str, v: int, enum: str) -> NoReturn:",
        '    raise EnumValueError(msg, name, v, f"not a value of enum {enum}")',
        "",
        "",
        "def _bad_flags(msg: str, name: str, v: int, flags: str, mask: int) -> NoReturn:",
        '    raise FlagBitsError(msg, name, v, f"bits 0x{v & ~mask:X} are not defined in {flags}")',
    ]
    for msg in defn.messages:
        cls = class_name(msg.name)
        out += ["", "", "@dataclass(frozen=True, slots=True)", f"class {cls}:"]
        out.append(f'    """{msg.name} (id 0x{msg.id:02X}, {", ".join(msg.legs)}; {msg.direction}).')
        if msg.doc:
            out += ["", *textwrap.wrap(msg.doc, 100, initial_indent="    ", subsequent_indent="    ")]
        out += ['    """', ""]
        for f in msg.fields:
            comment = textwrap.wrap(
                _field_comment(f), 100, initial_indent="    # ", subsequent_indent="    # "
            )
            out += [*comment, f"    {f.name}: {_py_type(f)}"]
        out += [
            "",
            f"    MSG_ID: ClassVar[int] = 0x{msg.id:02X}",
            f"    NAME: ClassVar[str] = {msg.name!r}",
            f"    LEGS: ClassVar[tuple[str, ...]] = {msg.legs!r}",
            f"    ROBOT_FIELD: ClassVar[bool] = {msg.robot_field}",
            f"    PAYLOAD_SIZE: ClassVar[int] = {msg.payload_size}",
            f"    STRUCT: ClassVar[struct.Struct] = struct.Struct({msg.struct_format('serial')!r})",
        ]
        if "radio" in msg.legs:
            out += [
                f"    RADIO_BODY_SIZE: ClassVar[int] = {msg.radio_body_size}",
                f"    RADIO_STRUCT: ClassVar[struct.Struct] = struct.Struct({msg.struct_format('radio')!r})",
            ]
        out += ["", "    def __post_init__(self) -> None:"]
        for f in msg.fields:
            out += _check_lines(msg, f)
        if not msg.fields:
            out.append("        pass")
        out += [
            "",
            "    def pack(self) -> bytes:",
            '        """The serial payload (little-endian fields)."""',
            *_call("        return self.STRUCT.pack(", [f"self.{f.name}" for f in msg.fields]),
        ]
        if "radio" in msg.legs:
            out += [
                "",
                "    def pack_radio(self) -> bytes:",
                '        """The radio body: msg_id followed by the radio fields."""',
                *_call(
                    f'        return b"\\x{msg.id:02x}" + self.RADIO_STRUCT.pack(',
                    [f"self.{f.name}" for f in msg.radio_fields],
                ),
            ]
    out += _decoders(defn)
    names = [class_name(m.name) for m in defn.messages]
    union = [f"    {n}" if i == 0 else f"    | {n}" for i, n in enumerate(names)]
    out += ["", "", "Message = (", *union, ")"]
    out += [*_call("MESSAGE_CLASSES: tuple[type[Message], ...] = (", names), ""]
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Generate protocol/messages.py from definition.yaml.")
    parser.add_argument("--check", action="store_true", help="exit 1 if the committed file is stale")
    args = parser.parse_args(argv)
    return write_or_check({OUTPUT: render(load_definition())}, args.check, "python -m protocol.generate")


if __name__ == "__main__":
    sys.exit(main())
