"""Write the message tables of ``protocol/README.md`` from the definition.

The README's prose is written by hand; everything between the markers
``<!-- BEGIN GENERATED -->`` and ``<!-- END GENERATED -->`` is rewritten by
``python -m protocol.gen_docs`` (``--check``: exit 1 when stale).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from protocol.gen_python import class_name
from protocol.generated import write_or_check
from protocol.schema import Definition, FieldDef, load_definition

README = Path(__file__).with_name("README.md")
BEGIN = "<!-- BEGIN GENERATED -->"
END = "<!-- END GENERATED -->"


def _range(f: FieldDef) -> str:
    if f.is_bytes:
        return "raw bytes"
    if f.enum:
        return f"enum `{f.enum}`"
    if f.flags:
        return f"flags `{f.flags}`"
    return f"{f.lo} … {f.hi}"


def _scale(f: FieldDef) -> str:
    if f.scale is not None:
        return f"× {f.scale:g} {f.unit or ''}".rstrip()
    return f.unit or ""


def render_tables(d: Definition) -> str:
    out = [
        BEGIN,
        "",
        f"Protocol version **{d.protocol_version}**, schema hash **0x{d.schema_hash:08X}**.",
        "",
        "### Message index",
        "",
        "| id | message | legs | direction | serial payload (B) | serial frame max (B) | radio body (B) |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for m in d.messages:
        radio = str(m.radio_body_size) if "radio" in m.legs else "—"
        out.append(
            f"| 0x{m.id:02X} | [{m.name}](#{m.name.lower()}) | {', '.join(m.legs)} | {m.direction} | "
            f"{m.payload_size} | {m.payload_size + 6} | {radio} |"
        )
    out += ["", "### Enumerations", ""]
    for group, members in d.enums.items():
        values = ", ".join(f"`{k}` = {v}" for k, v in members.items())
        out.append(f"- **{group}** (`{class_name(group)}`): {values}")
    out += ["", "### Flag sets (bit numbers; bit 0 is the least significant)", ""]
    for group, bits in d.flags.items():
        values = ", ".join(f"`{k}` = bit {v}" for k, v in bits.items())
        out.append(f"- **{group}** (`{class_name(group)}`): {values}; other bits must be 0")
    out += ["", "### Messages", ""]
    for m in d.messages:
        out += [f"#### {m.name}", "", f"id **0x{m.id:02X}**, legs: {', '.join(m.legs)}; {m.direction}.", ""]
        if m.doc:
            out += [m.doc, ""]
        if m.robot_field:
            out += ["On the radio leg the `robot` field is not sent (the radio pipe names the robot).", ""]
        out += ["| offset | field | type | valid range | scale / unit | meaning |",
                "| --- | --- | --- | --- | --- | --- |"]
        offset = 0
        for f in m.fields:
            out.append(f"| {offset} | `{f.name}` | {f.type} | {_range(f)} | {_scale(f)} | {f.doc} |")
            offset += f.size
        out += ["", f"Serial payload: {m.payload_size} bytes."]
        if "radio" in m.legs:
            out.append(f" Radio body: {m.radio_body_size} bytes (id + fields from offset "
                       f"{1 if m.robot_field else 0} of the table).")
        out.append("")
    out.append(END)
    return "\n".join(out)


def render(d: Definition, current: str) -> str:
    head, sep, rest = current.partition(BEGIN)
    if not sep or END not in rest:
        raise SystemExit(f"{README}: markers {BEGIN} / {END} not found")
    tail = rest.partition(END)[2]
    return head + render_tables(d) + tail


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Rewrite the generated tables in protocol/README.md.")
    parser.add_argument("--check", action="store_true", help="exit 1 if the committed tables are stale")
    args = parser.parse_args(argv)
    text = render(load_definition(), README.read_text(encoding="utf-8"))
    return write_or_check({README: text}, args.check, "python -m protocol.generate")


if __name__ == "__main__":
    sys.exit(main())
