"""Two protocol/README.md rules the vectors cannot show, checked on the C++ codec byte by byte.

* serial rule 3: `oversize` is counted the moment the 66th encoded byte arrives (no delimiter
  needed), once per frame, and the rest up to the next 0x00 is dropped; 65 bytes are not oversize;
* the radio READY's frozen prefix is read whatever the body's length (``radio_ready_prefix``),
  with the same answers as Python's ``protocol.codec.radio_ready_prefix``.
"""

from __future__ import annotations

import struct
import subprocess
from pathlib import Path

from cpp_build import HOST_COMPILERS, SANITIZE, compile_cpp

import protocol
from protocol.codec import radio_ready_prefix

PROGRAM = r"""
#include <stdio.h>
#include <stdlib.h>
#include "daftc_protocol.h"
using namespace daftc;

static int hexval(char c) { return c <= '9' ? c - '0' : (c | 0x20) - 'a' + 10; }

int main(int argc, char** argv) {
    FrameDecoder d;
    frame_decoder_init(&d);
    uint8_t id = 0; const uint8_t* p = nullptr; size_t n = 0;
    // 65 non-zero bytes of broken stuffing: nothing decided
    for (int i = 0; i < 65; ++i) {
        if (frame_decoder_push(&d, i == 0 ? 0x50 : 0x01, &id, &p, &n) != STATUS_NEED_MORE) return 10;
    }
    if (d.counters.oversize != 0 || d.counters.cobs != 0) return 11;
    if (frame_decoder_push(&d, 0x01, &id, &p, &n) != STATUS_ERR_OVERSIZE) return 12;  // the 66th
    if (d.counters.oversize != 1) return 13;
    for (int i = 0; i < 200; ++i) {
        if (frame_decoder_push(&d, 0x01, &id, &p, &n) != STATUS_NEED_MORE) return 14;
    }
    if (frame_decoder_push(&d, 0x00, &id, &p, &n) != STATUS_NEED_MORE) return 15;  // end of it
    if (d.counters.oversize != 1 || d.counters.cobs != 0) return 16;
    // radio READY prefixes from argv (hex bodies): print "version hash" or "none"
    for (int a = 1; a < argc; ++a) {
        uint8_t body[64]; size_t len = 0;
        for (const char* s = argv[a]; s[0] && s[1] && len < sizeof body; s += 2) {
            body[len++] = static_cast<uint8_t>(hexval(s[0]) * 16 + hexval(s[1]));
        }
        uint8_t v = 0; uint32_t h = 0;
        if (radio_ready_prefix(body, len, &v, &h)) printf("%u %lu\n", v, static_cast<unsigned long>(h));
        else printf("none\n");
    }
    return 0;
}
"""


def test_oversize_timing_and_ready_prefix_in_cpp(tmp_path: Path) -> None:
    src = tmp_path / "spec_rules.cpp"
    src.write_text(PROGRAM)
    exe = tmp_path / "spec_rules"
    compile_cpp(HOST_COMPILERS["g++"], [src], exe, *SANITIZE)
    v2 = (protocol.PROTOCOL_VERSION % 255) + 1
    bodies = [
        b"\x02" + struct.pack("<BI", v2, 0xA1B2C3D4) + bytes(14),  # a 20-byte v2 READY
        b"\x02" + struct.pack("<BI", v2, 0xA1B2C3D4),  # just the prefix
        b"\x02" + struct.pack("<BI", v2, 0xA1B2C3D4)[:4],  # one byte short
        protocol.Ready(protocol_version=protocol.PROTOCOL_VERSION, schema_hash=protocol.SCHEMA_HASH,
                       build_id=0, role=2, capabilities=0, max_robots=0).pack_radio(),
        b"\x11" + bytes(23),  # a TELEMETRY
        b"",
    ]
    proc = subprocess.run([str(exe), *(b.hex() or "" for b in bodies)], capture_output=True, text=True,
                          check=False)
    assert proc.returncode == 0, (proc.returncode, proc.stderr)
    want = []
    for b in bodies:
        r = radio_ready_prefix(b)
        want.append("none" if r is None else f"{r[0]} {r[1]}")
    assert proc.stdout.split("\n")[:-1] == want
    assert want[0] == f"{v2} {0xA1B2C3D4}" and want[2] == "none"
