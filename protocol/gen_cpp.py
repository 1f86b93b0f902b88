"""Generate the firmware's C++ codec, ``protocol/cpp/daftc_protocol.h``, from the definition.

``python -m protocol.gen_cpp`` rewrites the header; ``python -m protocol.gen_cpp --check``
exits 1 when the committed header differs from what the current definition produces
(``--output PATH`` points either mode at another file).

The header is C++11, header-only (``static inline`` functions and ``constexpr``
constants in ``namespace daftc``), uses no heap and no library beyond
``<stdint.h>``/``<stddef.h>``, and packs every field byte by byte in little-endian
order, so it behaves identically on the AVR and on a 64-bit host.  Its API is the
one in the project's protocol contract; ``protocol/cpp/README.md`` shows how to use
it.  The only input is :func:`protocol.schema.load_definition`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterable
from pathlib import Path

from protocol.generated import write_or_check
from protocol.schema import INT_TYPES, Definition, FieldDef, MessageDef, describe_field, load_definition

HEADER_PATH = Path(__file__).parent / "cpp" / "daftc_protocol.h"

#: YAML integer type -> C++ fixed-width type
C_TYPES = {
    "u8": "uint8_t",
    "u16": "uint16_t",
    "u32": "uint32_t",
    "i8": "int8_t",
    "i16": "int16_t",
    "i32": "int32_t",
}
#: the (de)serialisation helper in ``daftc::detail`` for each integer type
_ACCESSORS = {"u8": "u8", "u16": "u16", "u32": "u32", "i8": "i8", "i16": "i16", "i32": "i32"}

_INDENT = "    "


def camel(name: str) -> str:
    """``LINK_STATS`` -> ``LinkStats`` (the struct name)."""
    return "".join(part.capitalize() for part in name.split("_"))


def snake(name: str) -> str:
    """``LINK_STATS`` -> ``link_stats`` (the function prefix)."""
    return name.lower()


def flag_prefix(group: str) -> str:
    """Prefix of a flag set's bit masks: ``command_flags`` -> ``COMMAND_FLAG``, else upper-cased."""
    upper = group.upper()
    return upper[: -len("_FLAGS")] + "_FLAG" if upper.endswith("_FLAGS") else upper


def _literal(value: int, ftype: str, hex_digits: int = 0) -> str:
    """A C++ literal of ``value`` that has the right type on a 16-bit-int AVR and on a host.

    ``hex_digits`` > 0 writes a non-negative value in hexadecimal (for bit masks).
    """
    text = f"0x{value:0{hex_digits}X}" if hex_digits else str(value)
    if ftype == "u32":
        return f"{text}UL"
    if ftype == "i32":
        return f"{text}L"
    if ftype.startswith("u"):
        return f"{text}u"
    return text


def _mask_type(bits: Iterable[int]) -> str:
    top = max(bits)
    if top < 8:
        return "uint8_t"
    if top < 16:
        return "uint16_t"
    return "uint32_t"


def _comment(text: str, width: int = 100, prefix: str = "// ") -> list[str]:
    """Wrap ``text`` into ``//`` comment lines."""
    words = text.split()
    lines: list[str] = []
    line = ""
    for w in words:
        if line and len(prefix) + len(line) + 1 + len(w) > width:
            lines.append(prefix + line)
            line = w
        else:
            line = f"{line} {w}" if line else w
    if line:
        lines.append(prefix + line)
    return lines


def _range_conditions(f: FieldDef, expr: str, defn: Definition) -> list[str]:
    """C++ conditions that are true when ``expr`` (the field's value) is out of range."""
    if f.is_bytes:
        return []
    _, _, tlo, thi = INT_TYPES[f.type]
    assert f.lo is not None and f.hi is not None
    conds: list[str] = []
    if f.lo > tlo:
        conds.append(f"{expr} < {_literal(f.lo, f.type)}")
    if f.hi < thi:
        conds.append(f"{expr} > {_literal(f.hi, f.type)}")
    if f.enum is not None:
        values = sorted(defn.enums[f.enum].values())
        lo, hi = values[0], values[-1]
        if values == list(range(lo, hi + 1)):
            if lo > max(tlo, f.lo):
                conds.append(f"{expr} < {_literal(lo, f.type)}")
            if hi < min(thi, f.hi):
                conds.append(f"{expr} > {_literal(hi, f.type)}")
        else:
            alts = " && ".join(f"{expr} != {_literal(v, f.type)}" for v in values)
            conds.append(f"({alts})")
    if f.flags is not None:
        mask = sum(1 << b for b in defn.flags[f.flags].values())
        invalid = thi & ~mask if tlo == 0 else (1 << (8 * f.size)) - 1 & ~mask
        if invalid:
            if tlo == 0:
                conds.append(f"({expr} & {_literal(invalid, f.type, 2 * f.size)}) != 0u")
            else:  # a signed flags field: test the bits of its two's complement
                conds.append(f"(static_cast<uint32_t>({expr}) & {invalid}UL) != 0u")
    return conds


def _field_doc(f: FieldDef) -> str:
    flags = f"{flag_prefix(f.flags)}_*" if f.flags else None
    return describe_field(f, camel(f.enum) if f.enum else None, flags)


class _Writer:
    """Collects the header's lines."""

    def __init__(self) -> None:
        self.lines: list[str] = []

    def __call__(self, *lines: str) -> None:
        self.lines.extend(lines)

    def blank(self) -> None:
        if self.lines and self.lines[-1] != "":
            self.lines.append("")

    def text(self) -> str:
        return "\n".join(self.lines).rstrip() + "\n"


def _banner(w: _Writer, defn: Definition) -> None:
    w(
        "// daftc_protocol.h: the daftc wire protocol for C++11 firmware and host tools.",
        "//",
        "// GENERATED FILE, DO NOT EDIT.  Generated by protocol/gen_cpp.py from",
        "// protocol/definition.yaml; regenerate with `python -m protocol.gen_cpp`.",
        "// `python -m protocol.gen_cpp --check` (run by the test suite) fails when this file is stale.",
        "//",
        f"// protocol_version {defn.protocol_version}, schema hash 0x{defn.schema_hash:08X}.",
        "//",
        "// Header-only, no heap, no library beyond <stdint.h>/<stddef.h>.  Every field is packed byte by",
        "// byte, little-endian (never memcpy of a struct), so the AVR and a host agree on every byte.",
        "// Every function that can fail returns a daftc::Status; every read is bounded by the length",
        "// passed in; every range in the definition (min/max, enums, flag sets) is checked on encode",
        "// and on decode.  See protocol/cpp/README.md for usage and protocol/README.md for the wire",
        "// format.",
        "",
        "#ifndef DAFTC_PROTOCOL_H",
        "#define DAFTC_PROTOCOL_H",
        "",
        "#include <stddef.h>",
        "#include <stdint.h>",
        "#if defined(__AVR__)",
        "#include <util/crc16.h>",
        "#endif",
    )
    d = defn.defaults
    if d is not None:
        base = d.address_base
        w(
            "",
            "// The shared settings (definition.yaml `defaults:`), as macros so that fw_config.h can let",
            "// a -D override them.  Robot i's radio address: ADDRESS_BASE0..3 then i (TX_ADDR order).",
            f"#define DAFTC_DEFAULT_RF_CHANNEL {d.channel}",
            f"#define DAFTC_DEFAULT_RF_DATA_RATE {d.data_rate}",
            f"#define DAFTC_DEFAULT_TICK_US {d.tick_us}u",
            f"#define DAFTC_DEFAULT_RF_RETRIES {d.retries}",
            f"#define DAFTC_DEFAULT_RF_RETRY_DELAY {d.retry_delay}",
            *(f"#define DAFTC_DEFAULT_ADDRESS_BASE{i} 0x{b:02X}  // {chr(b)!r}" for i, b in enumerate(base)),
            f"#define DAFTC_DEFAULT_FAILSAFE_MS {d.failsafe_ms}u",
            f"#define DAFTC_DEFAULT_MAX_ROBOTS {d.max_robots}",
        )
    w("", "namespace daftc {")


def _constants(w: _Writer, defn: Definition) -> None:
    radio = defn.radio
    w.blank()
    w(
        "// ---- constants ------------------------------------------------------------------------",
        f"constexpr uint8_t PROTOCOL_VERSION = {defn.protocol_version}u;",
        f"constexpr uint32_t SCHEMA_HASH = 0x{defn.schema_hash:08X}UL;",
        f"constexpr size_t MAX_PAYLOAD = {defn.max_payload}u;        // payload bytes in one serial frame",
        "constexpr size_t FRAME_OVERHEAD = 4u;     // version + msg_id + CRC-16",
        f"constexpr size_t MAX_RAW_FRAME = {defn.max_raw_frame}u;      // version|msg_id|payload|crc16",
        f"constexpr size_t MAX_ENCODED_FRAME = {defn.max_encoded_frame}u;  // COBS(raw) + 0x00 delimiter",
        f"constexpr uint8_t FRAME_DELIMITER = 0x{int(defn.framing['delimiter']):02X}u;",
        "constexpr uint16_t CRC16_INIT = 0xFFFFu;  // CRC-16/IBM-3740, poly 0x1021, no reflection",
        f'constexpr uint16_t CRC16_CHECK = 0x{int(defn.framing["crc_check"]):04X}u;  // crc16("123456789")',
        f"constexpr size_t RADIO_MAX_PAYLOAD = {int(radio['max_payload'])}u;  // nRF24L01 payload limit",
        f"constexpr size_t RADIO_MAX_BODY = {int(radio['max_body'])}u;     // msg_id + fields",
        f"constexpr size_t RADIO_AUTH_TRAILER = {int(radio['auth_trailer'])}u;"
        "  // reserved: u32 counter + u32 tag",
    )
    w.blank()
    w(
        "// Every fallible function returns one of these.  The decoder's error statuses match the",
        "// counters of DecoderCounters (and of the Python FrameDecoder) one to one.",
        "enum Status : uint8_t {",
        "    STATUS_OK = 0,          // done",
        "    STATUS_NEED_MORE,       // frame_decoder_push: mid-frame (or idle fill), no message yet",
        "    STATUS_ERR_CRC,         // CRC-16 mismatch",
        "    STATUS_ERR_COBS,        // broken byte stuffing (a block runs past the delimiter)",
        "    STATUS_ERR_OVERSIZE,    // more than MAX_ENCODED_FRAME - 1 bytes before the delimiter",
        "    STATUS_ERR_TRUNCATED,   // decoded frame shorter than version + msg_id + CRC",
        "    STATUS_ERR_VERSION,     // protocol version byte is not PROTOCOL_VERSION",
        "    STATUS_ERR_UNKNOWN_ID,  // no message with this id on this leg",
        "    STATUS_ERR_LENGTH,      // payload/body length differs from the message's size",
        "    STATUS_ERR_RANGE,       // a field is outside its min/max, enum or flag set",
        "    STATUS_ERR_BUFFER       // output buffer too small, or a null pointer",
        "};",
    )
    w.blank()
    w("enum MsgId : uint8_t {")
    for i, m in enumerate(defn.messages):
        comma = "," if i + 1 < len(defn.messages) else ""
        w(f"    MSG_{m.name} = 0x{m.id:02X}{comma}")
    w("};")


def _enums_and_flags(w: _Writer, defn: Definition) -> None:
    w.blank()
    w("// ---- enums and flag sets ----------------------------------------------------------------")
    for group, members in defn.enums.items():
        w(f"enum {camel(group)} : uint8_t {{")
        items = list(members.items())
        for i, (key, value) in enumerate(items):
            comma = "," if i + 1 < len(items) else ""
            w(f"    {group.upper()}_{key.upper()} = {value}{comma}")
        w("};")
    for group, bits in defn.flags.items():
        ctype = _mask_type(bits.values())
        prefix = flag_prefix(group)
        w(f"// flag set {group}: bit masks")
        for key, bit in bits.items():
            w(f"constexpr {ctype} {prefix}_{key.upper()} = 0x{1 << bit:02X}u;  // bit {bit}")
        mask = sum(1 << b for b in bits.values())
        w(f"constexpr {ctype} {group.upper()}_MASK = 0x{mask:02X}u;  // every defined bit")


def _structs(w: _Writer, defn: Definition) -> None:
    w.blank()
    w(
        "// ---- messages: one plain struct each, fields in wire order --------------------------------",
        "// Physical value = raw * scale [unit] where the field has a scale.",
    )
    for m in defn.messages:
        w.blank()
        legs = "/".join(m.legs)
        w(*_comment(f"{m.name} (id 0x{m.id:02X}, {legs}, {m.direction}): {m.doc}"))
        w(f"struct {camel(m.name)} {{")
        for f in m.fields:
            decl = f"uint8_t {f.name}[{f.size}];" if f.is_bytes else f"{C_TYPES[f.type]} {f.name};"
            w(*_comment(_field_doc(f), prefix="    // "))
            w(f"    {decl}")
        w("};")
        up = m.name
        w(f"constexpr size_t {up}_PAYLOAD_SIZE = {m.payload_size}u;")
        if "radio" in m.legs:
            w(f"constexpr size_t {up}_RADIO_BODY_SIZE = {m.radio_body_size}u;")
        for f in m.fields:
            if f.scale is not None:
                w(f"constexpr float {up}_{f.name.upper()}_SCALE = {f.scale!r}f;")


def _helpers(w: _Writer) -> None:
    w.blank()
    w(
        "// ---- byte packing (little-endian) and CRC ------------------------------------------------",
        "namespace detail {",
        "static inline void put_u8(uint8_t* p, uint8_t v) { p[0] = v; }",
        "static inline void put_u16(uint8_t* p, uint16_t v) {",
        "    p[0] = static_cast<uint8_t>(v & 0xFFu);",
        "    p[1] = static_cast<uint8_t>((v >> 8) & 0xFFu);",
        "}",
        "static inline void put_u32(uint8_t* p, uint32_t v) {",
        "    p[0] = static_cast<uint8_t>(v & 0xFFu);",
        "    p[1] = static_cast<uint8_t>((v >> 8) & 0xFFu);",
        "    p[2] = static_cast<uint8_t>((v >> 16) & 0xFFu);",
        "    p[3] = static_cast<uint8_t>((v >> 24) & 0xFFu);",
        "}",
        "// signed values are sent as their two's complement (the conversion to unsigned is modular)",
        "static inline void put_i8(uint8_t* p, int8_t v) { p[0] = static_cast<uint8_t>(v); }",
        "static inline void put_i16(uint8_t* p, int16_t v) { put_u16(p, static_cast<uint16_t>(v)); }",
        "static inline void put_i32(uint8_t* p, int32_t v) { put_u32(p, static_cast<uint32_t>(v)); }",
        "static inline uint8_t get_u8(const uint8_t* p) { return p[0]; }",
        "static inline uint16_t get_u16(const uint8_t* p) {",
        "    return static_cast<uint16_t>(static_cast<uint16_t>(p[0]) | (static_cast<uint16_t>(p[1]) << 8));",
        "}",
        "static inline uint32_t get_u32(const uint8_t* p) {",
        "    return static_cast<uint32_t>(p[0]) | (static_cast<uint32_t>(p[1]) << 8) |",
        "           (static_cast<uint32_t>(p[2]) << 16) | (static_cast<uint32_t>(p[3]) << 24);",
        "}",
        "// two's complement back to signed without implementation-defined conversions",
        "static inline int8_t get_i8(const uint8_t* p) {",
        "    const uint8_t u = p[0];",
        "    return (u & 0x80u) ? static_cast<int8_t>(-1 - static_cast<int8_t>(0xFFu - u))",
        "                       : static_cast<int8_t>(u);",
        "}",
        "static inline int16_t get_i16(const uint8_t* p) {",
        "    const uint16_t u = get_u16(p);",
        "    return (u & 0x8000u) ? static_cast<int16_t>(-1 - static_cast<int16_t>(0xFFFFu - u))",
        "                         : static_cast<int16_t>(u);",
        "}",
        "static inline int32_t get_i32(const uint8_t* p) {",
        "    const uint32_t u = get_u32(p);",
        "    return (u & 0x80000000UL) ? static_cast<int32_t>(-1L - static_cast<int32_t>(0xFFFFFFFFUL - u))",
        "                              : static_cast<int32_t>(u);",
        "}",
        "static inline void copy_bytes(uint8_t* dst, const uint8_t* src, size_t n) {",
        "    for (size_t i = 0; i < n; ++i) dst[i] = src[i];",
        "}",
        "static inline uint16_t crc16_update(uint16_t crc, uint8_t byte) {",
        "#if defined(__AVR__)",
        "    // avr-libc's hand-written update for the same polynomial (0x1021, no reflection): about",
        "    // a quarter of the cycles of the loop below on the ATmega328",
        "    return _crc_xmodem_update(crc, byte);",
        "#else",
        "    crc = static_cast<uint16_t>(crc ^ (static_cast<uint16_t>(byte) << 8));",
        "    for (uint8_t bit = 0; bit < 8u; ++bit) {",
        "        crc = (crc & 0x8000u) ? static_cast<uint16_t>((crc << 1) ^ 0x1021u)",
        "                              : static_cast<uint16_t>(crc << 1);",
        "    }",
        "    return crc;",
        "#endif",
        "}",
        "}  // namespace detail",
        "",
        "// CRC-16/IBM-3740 (CCITT-FALSE): poly 0x1021, init 0xFFFF, no reflection, xorout 0.",
        "static inline uint16_t crc16(const uint8_t* data, size_t len) {",
        "    uint16_t crc = CRC16_INIT;",
        "    if (data == nullptr) return crc;",
        "    for (size_t i = 0; i < len; ++i) crc = detail::crc16_update(crc, data[i]);",
        "    return crc;",
        "}",
    )


def _size_lookups(w: _Writer, defn: Definition) -> None:
    ready = next((m for m in defn.messages if m.name == "READY" and "radio" in m.legs), None)
    if ready is not None and ready.frozen_prefix != 5:
        raise ValueError("READY's frozen prefix is protocol_version:u8 schema_hash:u32 (5 bytes)")
    w.blank()
    w(
        "// Payload size of a message carried on the serial leg; 0 if msg_id is not one.",
        "static inline size_t serial_payload_size(uint8_t msg_id) {",
        "    switch (msg_id) {",
    )
    for m in defn.messages:
        if "serial" in m.legs:
            w(f"    case MSG_{m.name}: return {m.name}_PAYLOAD_SIZE;")
    w("    default: return 0u;", "    }", "}")
    w(
        "// Body size (msg_id + fields) of a message carried on the radio leg; 0 if msg_id is not one.",
        "static inline size_t radio_body_size(uint8_t msg_id) {",
        "    switch (msg_id) {",
    )
    for m in defn.messages:
        if "radio" in m.legs:
            w(f"    case MSG_{m.name}: return {m.name}_RADIO_BODY_SIZE;")
    w("    default: return 0u;", "    }", "}")
    w(
        "// Checks a received radio body before dispatching on its id: STATUS_ERR_LENGTH when empty,",
        "// STATUS_ERR_UNKNOWN_ID when no radio message has body[0] as id, STATUS_ERR_LENGTH when the",
        "// length is not that message's body size; else STATUS_OK with *msg_id set.",
        "static inline Status radio_body_check(const uint8_t* body, size_t len, uint8_t* msg_id) {",
        "    if (body == nullptr || msg_id == nullptr) return STATUS_ERR_BUFFER;",
        "    if (len == 0u) return STATUS_ERR_LENGTH;",
        "    const size_t size = radio_body_size(body[0]);",
        "    if (size == 0u) return STATUS_ERR_UNKNOWN_ID;",
        "    if (len != size) return STATUS_ERR_LENGTH;",
        "    *msg_id = body[0];",
        "    return STATUS_OK;",
        "}",
    )
    if ready is None:  # a definition without a radio READY (the tests' synthetic ones)
        return
    w(
        "// The frozen prefix of a radio READY of any protocol version (protocol/README.md, \"The",
        "// robot's READY on the radio\"): true when body[0] is MSG_READY and at least the id and",
        "// protocol_version:u8 schema_hash:u32 (little-endian) are there, whatever the length; then",
        "// *version and *hash are set.  A READY of another version has another length, so",
        "// radio_body_check refuses it: this is how the gateway can still name its version.",
        "static inline bool radio_ready_prefix(const uint8_t* body, size_t len, uint8_t* version,",
        "                                      uint32_t* hash) {",
        "    if (body == nullptr || version == nullptr || hash == nullptr) return false;",
        "    if (len < 6u || body[0] != MSG_READY) return false;",
        "    *version = body[1];",
        "    *hash = static_cast<uint32_t>(body[2]) | (static_cast<uint32_t>(body[3]) << 8) |",
        "            (static_cast<uint32_t>(body[4]) << 16) | (static_cast<uint32_t>(body[5]) << 24);",
        "    return true;",
        "}",
    )


def _pack_lines(fields: Iterable[FieldDef], src: str, buf: str, start: int) -> list[str]:
    out: list[str] = []
    off = start
    for f in fields:
        if f.is_bytes:
            out.append(f"{_INDENT}detail::copy_bytes({buf} + {off}, {src}.{f.name}, {f.size}u);")
        else:
            out.append(f"{_INDENT}detail::put_{_ACCESSORS[f.type]}({buf} + {off}, {src}.{f.name});")
        off += f.size
    return out


def _unpack_lines(fields: Iterable[FieldDef], dst: str, buf: str, start: int) -> list[str]:
    out: list[str] = []
    off = start
    for f in fields:
        if f.is_bytes:
            out.append(f"{_INDENT}detail::copy_bytes({dst}.{f.name}, {buf} + {off}, {f.size}u);")
        else:
            out.append(f"{_INDENT}{dst}.{f.name} = detail::get_{_ACCESSORS[f.type]}({buf} + {off});")
        off += f.size
    return out


def _validate_body(fields: Iterable[FieldDef], defn: Definition, var: str) -> list[str]:
    out: list[str] = []
    for f in fields:
        conds = _range_conditions(f, f"{var}.{f.name}", defn)
        if conds:
            out.append(f"{_INDENT}if ({' || '.join(conds)}) return STATUS_ERR_RANGE;")
    return out


def _message_functions(w: _Writer, m: MessageDef, defn: Definition) -> None:
    t, s, up = camel(m.name), snake(m.name), m.name
    checks = _validate_body(m.fields, defn, "m")
    w.blank()
    w(f"// ---- {m.name} ----")
    w("// STATUS_OK when every field of m is within the definition's ranges, else STATUS_ERR_RANGE.")
    w(f"static inline Status {s}_validate(const {t}& m) {{")
    w(*(checks or [f"{_INDENT}(void)m;"]))
    w(f"{_INDENT}return STATUS_OK;", "}")
    w(
        f"// Serial payload: writes exactly {up}_PAYLOAD_SIZE bytes; *written = 0 on failure.",
        f"static inline Status {s}_encode(const {t}& m, uint8_t* out, size_t cap, size_t* written) {{",
        f"{_INDENT}if (written != nullptr) *written = 0u;",
        f"{_INDENT}if (out == nullptr || written == nullptr || cap < {up}_PAYLOAD_SIZE) {{",
        f"{_INDENT}{_INDENT}return STATUS_ERR_BUFFER;",
        f"{_INDENT}}}",
        f"{_INDENT}const Status st = {s}_validate(m);",
        f"{_INDENT}if (st != STATUS_OK) return st;",
    )
    w(*_pack_lines(m.fields, "m", "out", 0))
    w(f"{_INDENT}*written = {up}_PAYLOAD_SIZE;", f"{_INDENT}return STATUS_OK;", "}")
    w(
        f"// Serial payload of exactly {up}_PAYLOAD_SIZE bytes; *m is written only on STATUS_OK.",
        f"static inline Status {s}_decode(const uint8_t* in, size_t len, {t}* m) {{",
        f"{_INDENT}if (in == nullptr || m == nullptr) return STATUS_ERR_BUFFER;",
        f"{_INDENT}if (len != {up}_PAYLOAD_SIZE) return STATUS_ERR_LENGTH;",
        f"{_INDENT}{t} t;",
    )
    w(*_unpack_lines(m.fields, "t", "in", 0))
    w(
        f"{_INDENT}const Status st = {s}_validate(t);",
        f"{_INDENT}if (st != STATUS_OK) return st;",
        f"{_INDENT}*m = t;",
        f"{_INDENT}return STATUS_OK;",
        "}",
    )
    if "radio" not in m.legs:
        return
    rchecks = _validate_body(m.radio_fields, defn, "m")
    dropped = " (without robot)" if m.robot_field else ""
    w(
        "namespace detail {",
        f"static inline Status {s}_validate_radio(const {t}& m) {{",
    )
    w(*(rchecks or [f"{_INDENT}(void)m;"]))
    w(f"{_INDENT}return STATUS_OK;", "}", "}  // namespace detail")
    w(
        f"// Radio body: msg_id then the fields{dropped}, exactly {up}_RADIO_BODY_SIZE bytes.",
        f"static inline Status {s}_radio_encode(const {t}& m, uint8_t* out, size_t cap, size_t* written) {{",
        f"{_INDENT}if (written != nullptr) *written = 0u;",
        f"{_INDENT}if (out == nullptr || written == nullptr || cap < {up}_RADIO_BODY_SIZE) {{",
        f"{_INDENT}{_INDENT}return STATUS_ERR_BUFFER;",
        f"{_INDENT}}}",
        f"{_INDENT}const Status st = detail::{s}_validate_radio(m);",
        f"{_INDENT}if (st != STATUS_OK) return st;",
        f"{_INDENT}out[0] = MSG_{up};",
    )
    w(*_pack_lines(m.radio_fields, "m", "out", 1))
    w(f"{_INDENT}*written = {up}_RADIO_BODY_SIZE;", f"{_INDENT}return STATUS_OK;", "}")
    keep = " m->robot is left untouched (the radio pipe names the robot)." if m.robot_field else ""
    w(
        f"// Radio body of exactly {up}_RADIO_BODY_SIZE bytes starting with MSG_{up}; *m is written only",
        f"// on STATUS_OK.{keep}",
        f"static inline Status {s}_radio_decode(const uint8_t* in, size_t len, {t}* m) {{",
        f"{_INDENT}if (in == nullptr || m == nullptr) return STATUS_ERR_BUFFER;",
        f"{_INDENT}if (len == 0u) return STATUS_ERR_LENGTH;",
        f"{_INDENT}if (in[0] != MSG_{up}) return STATUS_ERR_UNKNOWN_ID;",
        f"{_INDENT}if (len != {up}_RADIO_BODY_SIZE) return STATUS_ERR_LENGTH;",
        f"{_INDENT}{t} t;",
    )
    w(*_unpack_lines(m.radio_fields, "t", "in", 1))
    w(
        f"{_INDENT}const Status st = detail::{s}_validate_radio(t);",
        f"{_INDENT}if (st != STATUS_OK) return st;",
    )
    for f in m.radio_fields:
        if f.is_bytes:
            w(f"{_INDENT}detail::copy_bytes(m->{f.name}, t.{f.name}, {f.size}u);")
        else:
            w(f"{_INDENT}m->{f.name} = t.{f.name};")
    w(f"{_INDENT}return STATUS_OK;", "}")


def _frame_encoder(w: _Writer, defn: Definition) -> None:
    w.blank()
    w(
        "// ---- serial frame encoder -----------------------------------------------------------------",
        "namespace detail {",
        "// Byte i of the raw frame version|msg_id|payload|crc16 (crc high byte first).",
        "static inline uint8_t raw_byte(size_t i, uint8_t version, uint8_t msg_id, const uint8_t* payload,",
        "                               size_t len, uint16_t crc) {",
        "    if (i == 0u) return version;",
        "    if (i == 1u) return msg_id;",
        "    if (i < len + 2u) return payload[i - 2u];",
        "    if (i == len + 2u) return static_cast<uint8_t>(crc >> 8);",
        "    return static_cast<uint8_t>(crc & 0xFFu);",
        "}",
        "}  // namespace detail",
        "",
        "// COBS(version|msg_id|payload|crc16) + 0x00 for ANY version and id (no check that the id is",
        "// known or the length right; test tools use it to craft bad frames).  len <= MAX_PAYLOAD, else",
        "// STATUS_ERR_OVERSIZE.  Writes exactly len + FRAME_OVERHEAD + 2 bytes (one COBS code byte per",
        "// 254 data bytes, never more than one here, and the delimiter).",
        "static inline Status frame_encode_raw(uint8_t version, uint8_t msg_id, const uint8_t* payload,",
        "                                      size_t len, uint8_t* out, size_t cap, size_t* written) {",
        "    if (written != nullptr) *written = 0u;",
        "    if (out == nullptr || written == nullptr || (payload == nullptr && len != 0u)) {",
        "        return STATUS_ERR_BUFFER;",
        "    }",
        "    if (len > MAX_PAYLOAD) return STATUS_ERR_OVERSIZE;",
        "    const size_t raw_len = len + FRAME_OVERHEAD;",
        "    if (cap < raw_len + 2u) return STATUS_ERR_BUFFER;",
        "    uint16_t crc = detail::crc16_update(detail::crc16_update(CRC16_INIT, version), msg_id);",
        "    for (size_t i = 0; i < len; ++i) crc = detail::crc16_update(crc, payload[i]);",
        "    size_t code_at = 0u;  // where the current block's code byte goes",
        "    size_t o = 1u;        // next output position",
        "    uint8_t code = 1u;    // 1 + data bytes in the current block",
        "    for (size_t i = 0; i < raw_len; ++i) {",
        "        const uint8_t b = detail::raw_byte(i, version, msg_id, payload, len, crc);",
        "        if (b == 0u) {",
        "            out[code_at] = code;",
        "            code_at = o++;",
        "            code = 1u;",
        "        } else {",
        "            out[o++] = b;",
        "            ++code;",
        "            if (code == 0xFFu && i + 1u < raw_len) {",
        "                out[code_at] = code;",
        "                code_at = o++;",
        "                code = 1u;",
        "            }",
        "        }",
        "    }",
        "    out[code_at] = code;",
        "    out[o++] = FRAME_DELIMITER;",
        "    *written = o;",
        "    return STATUS_OK;",
        "}",
        "",
        "// A whole serial frame of a serial message: COBS(raw) + 0x00, at most MAX_ENCODED_FRAME bytes.",
        "// STATUS_ERR_UNKNOWN_ID if msg_id is not a serial message, STATUS_ERR_LENGTH if len is not its",
        "// payload size.  (It does not range-check the payload: build it with <message>_encode.)",
        "static inline Status frame_encode(uint8_t msg_id, const uint8_t* payload, size_t len, uint8_t* out,",
        "                                  size_t cap, size_t* written) {",
        "    if (written != nullptr) *written = 0u;",
        "    const size_t size = serial_payload_size(msg_id);",
        "    if (size == 0u) return STATUS_ERR_UNKNOWN_ID;",
        "    if (len != size) return STATUS_ERR_LENGTH;",
        "    return frame_encode_raw(PROTOCOL_VERSION, msg_id, payload, len, out, cap, written);",
        "}",
    )
    for m in defn.messages:
        if "serial" not in m.legs:
            continue
        t, s, up = camel(m.name), snake(m.name), m.name
        w(
            f"// {m.name} as a whole serial frame (payload encode + frame_encode).",
            f"static inline Status {s}_frame_encode(const {t}& m, uint8_t* out, size_t cap,",
            f"{' ' * (len(s) + 35)}size_t* written) {{",
            f"{_INDENT}uint8_t payload[{up}_PAYLOAD_SIZE];",
            f"{_INDENT}size_t n = 0u;",
            f"{_INDENT}if (written != nullptr) *written = 0u;",
            f"{_INDENT}const Status st = {s}_encode(m, payload, sizeof payload, &n);",
            f"{_INDENT}if (st != STATUS_OK) return st;",
            f"{_INDENT}return frame_encode(MSG_{up}, payload, n, out, cap, written);",
            "}",
        )


_DECODER_INVARIANTS = """\
// ---- serial stream decoder ------------------------------------------------------------------
// frame_decoder_push consumes one byte at a time and undoes COBS as the bytes arrive, so it needs
// only a buffer of MAX_RAW_FRAME bytes.  A frame is checked in this order, each failure bumping
// exactly one counter (the same order and names as the Python protocol.FrameDecoder):
//   oversize (more than MAX_ENCODED_FRAME - 1 encoded bytes; counted when the limit is passed,
//   then the rest up to the next 0x00 is discarded), cobs, truncated (raw < 4 bytes), crc,
//   version, unknown_id (not a serial message), bad_length.  An empty frame (0x00 0x00) is idle
//   fill: NEED_MORE, nothing counted.  Range checks belong to the per-message *_decode.
//
// INVARIANTS (asserted after every push by protocol/fuzz/fuzz_frame_decoder.cpp):
//   I1  d->enc_len <= MAX_ENCODED_FRAME - 1 and d->raw_len <= MAX_RAW_FRAME, always; the decoder
//       never writes outside d->buf and never reads a byte it was not given.
//   I2  d->raw_len + 1 <= d->enc_len whenever d->enc_len > 0 (COBS never grows on decoding).
//   I3  each push changes the counters by exactly one of: nothing (STATUS_NEED_MORE); frames += 1
//       (STATUS_OK); the one counter named by the returned error status += 1.  Counters never
//       decrease (modulo 2^16: they wrap, like LINK_STATS's).
//   I4  on STATUS_OK: *payload_len == serial_payload_size(*msg_id) != 0, and *payload ..
//       *payload + *payload_len lies inside d->buf; the outputs are written only on STATUS_OK.
//   I5  a push returns STATUS_OK, STATUS_NEED_MORE or one of the frame errors (never
//       STATUS_ERR_RANGE or STATUS_ERR_BUFFER); only a 0x00 byte can complete a frame (OK or any
//       error but oversize), and only a non-zero byte can report STATUS_ERR_OVERSIZE.
//   I6  after any bytes, 0x00 followed by frame_encode(id, p, n) yields STATUS_OK with id, p, n.
//   I7  <message>_decode returns STATUS_OK exactly when <message>_encode of the result succeeds,
//       and then re-encodes the identical bytes; on any error *m is untouched.
"""


def _frame_decoder(w: _Writer) -> None:
    w.blank()
    w(*_DECODER_INVARIANTS.rstrip("\n").split("\n"))
    w(
        "struct DecoderCounters {",
        "    uint16_t frames;      // good frames returned (STATUS_OK)",
        "    uint16_t cobs;",
        "    uint16_t oversize;",
        "    uint16_t crc;",
        "    uint16_t truncated;",
        "    uint16_t version;",
        "    uint16_t unknown_id;",
        "    uint16_t bad_length;",
        "};",
        "",
        "struct FrameDecoder {",
        "    uint8_t buf[MAX_RAW_FRAME];  // the decoded raw frame so far",
        "    uint8_t raw_len;             // bytes in buf",
        "    uint8_t enc_len;             // encoded bytes of the current frame seen so far",
        "    uint8_t block_left;          // data bytes left in the current COBS block (0: next is a code)",
        "    uint8_t zero_pending;        // the current block ends with an implied 0x00 (its code < 0xFF)",
        "    uint8_t discarding;          // oversize: drop bytes up to the next 0x00",
        "    uint8_t last_bad_version;    // version byte of the last frame counted as `version`",
        "    DecoderCounters counters;",
        "};",
        "",
        "static inline void frame_decoder_init(FrameDecoder* d) {",
        "    if (d == nullptr) return;",
        "    for (size_t i = 0; i < MAX_RAW_FRAME; ++i) d->buf[i] = 0u;",
        "    d->raw_len = 0u;",
        "    d->enc_len = 0u;",
        "    d->block_left = 0u;",
        "    d->zero_pending = 0u;",
        "    d->discarding = 0u;",
        "    d->last_bad_version = 0u;",
        "    d->counters.frames = 0u;",
        "    d->counters.cobs = 0u;",
        "    d->counters.oversize = 0u;",
        "    d->counters.crc = 0u;",
        "    d->counters.truncated = 0u;",
        "    d->counters.version = 0u;",
        "    d->counters.unknown_id = 0u;",
        "    d->counters.bad_length = 0u;",
        "}",
        "",
        "namespace detail {",
        "static inline void frame_decoder_restart(FrameDecoder* d) {",
        "    d->raw_len = 0u;",
        "    d->enc_len = 0u;",
        "    d->block_left = 0u;",
        "    d->zero_pending = 0u;",
        "    d->discarding = 0u;",
        "}",
        "static inline Status count(uint16_t* counter, Status st) {",
        "    *counter = static_cast<uint16_t>(*counter + 1u);",
        "    return st;",
        "}",
        "static inline Status frame_decoder_finish(FrameDecoder* d, uint8_t* msg_id,",
        "                                          const uint8_t** payload, size_t* payload_len) {",
        "    const size_t n = d->raw_len;",
        "    const uint8_t left = d->block_left;",
        "    frame_decoder_restart(d);",
        "    DecoderCounters& c = d->counters;",
        "    if (left != 0u) return count(&c.cobs, STATUS_ERR_COBS);",
        "    if (n < FRAME_OVERHEAD) return count(&c.truncated, STATUS_ERR_TRUNCATED);",
        "    const uint16_t got =",
        "        static_cast<uint16_t>((static_cast<uint16_t>(d->buf[n - 2u]) << 8) | d->buf[n - 1u]);",
        "    if (crc16(d->buf, n - 2u) != got) return count(&c.crc, STATUS_ERR_CRC);",
        "    if (d->buf[0] != PROTOCOL_VERSION) {",
        "        d->last_bad_version = d->buf[0];",
        "        return count(&c.version, STATUS_ERR_VERSION);",
        "    }",
        "    const size_t size = serial_payload_size(d->buf[1]);",
        "    if (size == 0u) return count(&c.unknown_id, STATUS_ERR_UNKNOWN_ID);",
        "    if (n - FRAME_OVERHEAD != size) return count(&c.bad_length, STATUS_ERR_LENGTH);",
        "    if (msg_id == nullptr || payload == nullptr || payload_len == nullptr) {",
        "        return STATUS_ERR_BUFFER;  // a good frame, but nowhere to put it",
        "    }",
        "    *msg_id = d->buf[1];",
        "    *payload = d->buf + 2;",
        "    *payload_len = size;",
        "    return count(&c.frames, STATUS_OK);",
        "}",
        "}  // namespace detail",
        "",
        "// Push one received byte.  STATUS_NEED_MORE mid-frame; STATUS_OK when a frame of a known serial",
        "// message with the right payload length completed (*msg_id, *payload, *payload_len set; payload",
        "// points into the decoder and stays valid until the next push); otherwise the error status",
        "// (already counted).  Range checks are done by the per-message *_decode function, not here.",
        "// (STATUS_ERR_BUFFER, counted nowhere, only if d is null or a good frame has null outputs.)",
        "static inline Status frame_decoder_push(FrameDecoder* d, uint8_t byte, uint8_t* msg_id,",
        "                                        const uint8_t** payload, size_t* payload_len) {",
        "    if (d == nullptr) return STATUS_ERR_BUFFER;",
        "    if (byte == FRAME_DELIMITER) {",
        "        if (d->discarding != 0u || d->enc_len == 0u) {  // end of a counted oversize, or idle fill",
        "            detail::frame_decoder_restart(d);",
        "            return STATUS_NEED_MORE;",
        "        }",
        "        return detail::frame_decoder_finish(d, msg_id, payload, payload_len);",
        "    }",
        "    if (d->discarding != 0u) return STATUS_NEED_MORE;",
        "    if (d->enc_len >= MAX_ENCODED_FRAME - 1u) {",
        "        detail::frame_decoder_restart(d);",
        "        d->discarding = 1u;",
        "        return detail::count(&d->counters.oversize, STATUS_ERR_OVERSIZE);",
        "    }",
        "    ++d->enc_len;",
        "    if (d->block_left == 0u) {  // a COBS code byte: the previous block's implied zero, if any",
        "        if (d->enc_len > 1u && d->zero_pending != 0u) {",
        "            if (d->raw_len >= MAX_RAW_FRAME) {  // unreachable (I2); kept as a hard bound",
        "                detail::frame_decoder_restart(d);",
        "                d->discarding = 1u;",
        "                return detail::count(&d->counters.oversize, STATUS_ERR_OVERSIZE);",
        "            }",
        "            d->buf[d->raw_len++] = 0u;",
        "        }",
        "        d->block_left = static_cast<uint8_t>(byte - 1u);",
        "        d->zero_pending = (byte != 0xFFu) ? 1u : 0u;",
        "        return STATUS_NEED_MORE;",
        "    }",
        "    if (d->raw_len >= MAX_RAW_FRAME) {  // unreachable (I2); kept as a hard bound",
        "        detail::frame_decoder_restart(d);",
        "        d->discarding = 1u;",
        "        return detail::count(&d->counters.oversize, STATUS_ERR_OVERSIZE);",
        "    }",
        "    d->buf[d->raw_len++] = byte;",
        "    --d->block_left;",
        "    return STATUS_NEED_MORE;",
        "}",
    )


def _limits(f: FieldDef, defn: Definition) -> tuple[int, int, int, bool]:
    """(lo, hi, invalid flag bits, enum has gaps) of an integer field, as data."""
    assert f.lo is not None and f.hi is not None
    lo, hi, gaps = f.lo, f.hi, False
    if f.enum is not None:
        values = sorted(defn.enums[f.enum].values())
        lo, hi = max(lo, values[0]), min(hi, values[-1])
        gaps = values != list(range(values[0], values[-1] + 1))
    invalid = 0
    if f.flags is not None:
        invalid = ((1 << (8 * f.size)) - 1) & ~sum(1 << b for b in defn.flags[f.flags].values())
    return lo, hi, invalid, gaps


def _bound(value: int, ftype: str) -> str:
    """A literal for a limit; the most negative i32 is spelled so that it stays a long."""
    if ftype == "i32" and value == -0x80000000:
        return "(-2147483647L - 1)"
    return _literal(value, ftype)


def _x_macros(w: _Writer, defn: Definition) -> None:
    w.blank()
    w(
        "}  // namespace daftc",
        "",
        "// ---- X-macros: iterate over messages and fields in generic code (tests, logging) ----------",
        "// DAFTC_MESSAGES(X) calls X(NAME, Type, snake_name) for every message;",
        "// DAFTC_RADIO_MESSAGES(X) only for those carried on the radio leg;",
        "// DAFTC_FIELDS_<NAME>(I, B) calls I(field) for each integer field and B(field, N) for each",
        "// bytesN field, in wire order.",
        "// DAFTC_LIMITS_<NAME>(L) calls L(field, lo, hi, invalid_bits) for each integer field: the",
        "// accepted range (min/max, narrowed to the enum's values) and the bits outside its flag set.",
        "// Written as data, independently of <message>_validate, so tests can cross-check that code;",
        "// DAFTC_LIMITS_EXACT is 1 when these limits are exactly what _validate accepts (no enum with",
        "// gaps), so that a value outside no limit must validate.",
    )
    rows = [f"    X({m.name}, {camel(m.name)}, {snake(m.name)})" for m in defn.messages]
    w("#define DAFTC_MESSAGES(X) \\", *(r + " \\" for r in rows[:-1]), rows[-1])
    radio = [f"    X({m.name}, {camel(m.name)}, {snake(m.name)})" for m in defn.messages if "radio" in m.legs]
    w("#define DAFTC_RADIO_MESSAGES(X) \\", *(r + " \\" for r in radio[:-1]), radio[-1])
    for m in defn.messages:
        items = [f"B({f.name}, {f.size})" if f.is_bytes else f"I({f.name})" for f in m.fields]
        w(f"#define DAFTC_FIELDS_{m.name}(I, B) {' '.join(items)}")
    exact = True
    for m in defn.messages:
        limits: list[str] = []
        for f in m.fields:
            if f.is_bytes:
                continue
            lo, hi, invalid, gaps = _limits(f, defn)
            exact = exact and not gaps
            limits.append(f"L({f.name}, {_bound(lo, f.type)}, {_bound(hi, f.type)}, 0x{invalid:X}UL)")
        w(f"#define DAFTC_LIMITS_{m.name}(L) {' '.join(limits)}".rstrip())
    w(f"#define DAFTC_LIMITS_EXACT {int(exact)}")
    w("", "#endif  // DAFTC_PROTOCOL_H")


def render(defn: Definition) -> str:
    """The whole text of ``daftc_protocol.h`` for ``defn``."""
    for m in defn.messages:
        if "serial" in m.legs and m.payload_size == 0:
            # serial_payload_size() uses 0 for "not a serial message"
            raise ValueError(f"{m.name}: a serial message with an empty payload is not supported")
    if defn.max_raw_frame > 254:
        raise ValueError("the decoder's uint8_t lengths need MAX_RAW_FRAME <= 254")
    w = _Writer()
    _banner(w, defn)
    _constants(w, defn)
    _enums_and_flags(w, defn)
    _structs(w, defn)
    _helpers(w)
    _size_lookups(w, defn)
    for m in defn.messages:
        _message_functions(w, m, defn)
    _frame_encoder(w, defn)
    _frame_decoder(w)
    _x_macros(w, defn)
    return w.text()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m protocol.gen_cpp", description=__doc__.split("\n")[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if the header is stale, write nothing")
    parser.add_argument("--output", type=Path, default=HEADER_PATH, help="header path (default: %(default)s)")
    args = parser.parse_args(argv)
    return write_or_check({args.output: render(load_definition())}, args.check, "python -m protocol.gen_cpp")


if __name__ == "__main__":
    sys.exit(main())
