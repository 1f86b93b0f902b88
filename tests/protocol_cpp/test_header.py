"""The generated C++ header: current, warning-free on avr-g++/g++/clang++, small on the AVR.

* the committed protocol/cpp/daftc_protocol.h is exactly what protocol.gen_cpp renders from the
  current definition (so it is never stale), and ``--check`` says so with its exit status;
* it compiles with -Wall -Wextra -Werror: avr-g++ -Os for the ATmega328P, g++ and clang++ -std=c++11
  -pedantic on the host, through a translation unit that calls every function;
* the host self-test (protocol/cpp_tests/host_selftest.cpp), linked from three translation units
  that include the header, passes under ASan and UBSan with both host compilers;
* the serial receive path (frame decoder + every message decoder) fits a stated flash and RAM
  budget on the ATmega328P.
"""

from __future__ import annotations

import logging
import re
import subprocess
import sys
from pathlib import Path

import pytest
from cpp_build import AVR_COMPILER, CPP_TESTS, HOST_COMPILERS, ROOT, SANITIZE, compile_cpp

from protocol.gen_cpp import HEADER_PATH, render
from protocol.schema import load_definition

log = logging.getLogger(__name__)

#: flash budget for the whole serial receive path (frame decoder and all ten message decoders) on
#: the ATmega328P: 1/8 of its 32 KiB, the rest is for the firmware.  It measures about 2.1 KB.
AVR_RX_TEXT_BUDGET = 4096
#: flash budget of frame_decoder_push + init alone (COBS, CRC, id and length checks); about 0.75 KB
AVR_PUSH_TEXT_BUDGET = 1024
#: RAM of one FrameDecoder: the MAX_RAW_FRAME buffer, 6 state bytes, 8 u16 counters
FRAME_DECODER_RAM = 64 + 6 + 16


def test_committed_header_is_current() -> None:
    assert HEADER_PATH.read_text(encoding="utf-8") == render(load_definition()), (
        "protocol/cpp/daftc_protocol.h is stale: run `python -m protocol.gen_cpp` and commit it"
    )


def _gen(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "protocol.gen_cpp", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
    )


def test_check_flag_reports_stale_and_current(tmp_path: Path) -> None:
    assert _gen("--check").returncode == 0
    out = tmp_path / "daftc_protocol.h"
    assert _gen("--check", "--output", str(out)).returncode == 1  # missing
    assert _gen("--output", str(out)).returncode == 0
    assert out.read_text() == HEADER_PATH.read_text()
    assert _gen("--check", "--output", str(out)).returncode == 0
    out.write_text(out.read_text().replace("MSG_COMMAND = 0x10", "MSG_COMMAND = 0x11"))
    stale = _gen("--check", "--output", str(out))
    assert stale.returncode == 1
    assert "stale" in stale.stderr


def test_header_says_generated_and_names_the_definition() -> None:
    text = HEADER_PATH.read_text()
    head = "\n".join(text.splitlines()[:6])
    assert "GENERATED FILE, DO NOT EDIT" in head
    assert "protocol/definition.yaml" in head
    defn = load_definition()
    assert f"SCHEMA_HASH = 0x{defn.schema_hash:08X}UL;" in text
    for m in defn.messages:
        assert f"MSG_{m.name} = 0x{m.id:02X}" in text
        assert f"{m.name}_PAYLOAD_SIZE = {m.payload_size}u;" in text


def test_invariants_are_written_in_the_decoder_section() -> None:
    text = HEADER_PATH.read_text()
    section = text[text.index("// ---- serial stream decoder") :]
    for label in ("I1", "I2", "I3", "I4", "I5", "I6", "I7"):
        assert f"//   {label} " in section[: section.index("struct DecoderCounters")]


@pytest.mark.parametrize("compiler", ["avr-g++", *sorted(HOST_COMPILERS)])
def test_every_function_compiles_warning_free(compiler: str, cpp_build_dir: Path) -> None:
    command = AVR_COMPILER if compiler == "avr-g++" else HOST_COMPILERS[compiler]
    obj = cpp_build_dir / f"use_everything-{compiler}.o"
    compile_cpp(command, [CPP_TESTS / "use_everything.cpp"], obj, "-c")
    assert obj.stat().st_size > 0


@pytest.mark.parametrize("compiler", sorted(HOST_COMPILERS))
def test_host_selftest_passes_under_sanitizers(compiler: str, cpp_build_dir: Path) -> None:
    exe = cpp_build_dir / f"host_selftest-{compiler}"
    sources = [CPP_TESTS / n for n in ("host_selftest.cpp", "use_everything.cpp", "use_everything_b.cpp")]
    compile_cpp(HOST_COMPILERS[compiler], sources, exe, *SANITIZE)
    proc = subprocess.run([str(exe)], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    match = re.search(r"selftest: (\d+) checks, 0 failed", proc.stdout)
    assert match and int(match.group(1)) >= 100, proc.stdout


def _avr_sizes(obj: Path) -> dict[str, int]:
    """Symbol sizes of an AVR object (avr-nm -S)."""
    proc = subprocess.run(["avr-nm", "-S", str(obj)], capture_output=True, text=True, check=True)
    sizes: dict[str, int] = {}
    for line in proc.stdout.splitlines():
        parts = line.split()
        if len(parts) == 4:
            sizes[parts[3]] = int(parts[1], 16)
    return sizes


def _avr_text_bss(obj: Path) -> tuple[int, int]:
    proc = subprocess.run(["avr-size", str(obj)], capture_output=True, text=True, check=True)
    text, _data, bss = (int(x) for x in proc.stdout.splitlines()[1].split()[:3])
    return text, bss


@pytest.mark.parametrize(
    ("variant", "flags", "budget"),
    [
        ("rx-all-messages", (), AVR_RX_TEXT_BUDGET),
        ("push-only", ("-DDAFTC_PUSH_ONLY",), AVR_PUSH_TEXT_BUDGET),
    ],
)
def test_avr_decoder_fits_its_budget(
    variant: str, flags: tuple[str, ...], budget: int, cpp_build_dir: Path
) -> None:
    obj = cpp_build_dir / f"avr_decoder_size-{variant}.o"
    compile_cpp(AVR_COMPILER, [CPP_TESTS / "avr_decoder_size.cpp"], obj, "-c", *flags)
    text, bss = _avr_text_bss(obj)
    symbols = _avr_sizes(obj)
    log.info("avr-g++ -Os atmega328p %s: .text %d B, .bss %d B", variant, text, bss)
    assert 0 < text <= budget, f"{variant}: {text} B of flash exceeds the {budget} B budget"
    assert symbols["g_decoder"] == FRAME_DECODER_RAM
    assert symbols["daftc_rx"] > 0


def test_readme_examples_compile_for_the_avr(cpp_build_dir: Path) -> None:
    readme = (ROOT / "protocol" / "cpp" / "README.md").read_text()
    blocks = re.findall(r"```cpp\n(.*?)```", readme, re.S)
    assert len(blocks) >= 3
    source = cpp_build_dir / "readme_examples.cpp"
    source.write_text('#include "readme_prelude.h"\n' + "\n".join(blocks))
    obj = cpp_build_dir / "readme_examples.o"
    compile_cpp(AVR_COMPILER, [source], obj, "-c")
    assert obj.stat().st_size > 0
