"""AES-128 and AES-CMAC on the AVR: the published vectors and the cycle figures, in simavr.

tools/auth_bench.cpp (part of `make -C firmware cycles`) runs FIPS-197 and RFC 4493 (the tables
of the host tests, firmware/tests/auth_vectors.h), the AVR's assembly AES against the portable C
one (the host builds' cipher) on the chip, and a seal/open of a 24-byte unit on the ATmega328P
model, and the robot's EEPROM handling (src/hw/auth_eeprom.cpp) on simavr's EEPROM.
The vectors and the EEPROM checks must all pass; the cycle figures are reported, not asserted
(docs/security.md quotes them), apart from their being present and ordered sensibly.
"""

from __future__ import annotations

import re
import subprocess

from fw_build import BUILD, FIRMWARE, make

LINE = re.compile(r"(\w+) robots=0 cycles=(\d+)")
FIGURES = ["aes128_init", "aes128_block", "cmac_init", "auth_tag_24", "auth_seal_24",
           "auth_open_24", "auth_open_forged_24", "auth_open_command_unit_8", "ct_equal_4", "vectors_checked",
           "vectors_failed", "auth_endpoint_ram", "stack_unused_bytes", "eeprom_reservation_write_us",
           "eeprom_checked", "eeprom_failed", "aes128_block_portable", "aes_asm_checked",
           "aes_asm_mismatch"]


def test_vectors_pass_on_the_avr_and_every_figure_is_reported() -> None:
    proc = make("build/auth_bench.elf", timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    run = subprocess.run([str(FIRMWARE / "tools" / "measure_cycles.sh"), str(BUILD / "auth_bench.elf")],
                         capture_output=True, text=True, timeout=300, check=False)
    assert run.returncode == 0, run.stdout + run.stderr
    figures = {m.group(1): int(m.group(2)) for m in LINE.finditer(run.stdout)}
    assert sorted(figures) == sorted(FIGURES), run.stdout
    assert figures["vectors_checked"] == 11  # 2 AES, K1, K2, 4 CMAC, 2 opens, one forged open
    assert figures["vectors_failed"] == 0
    # the AVR's assembly cipher against the portable C one on the chip (16 keys x 16 chained blocks)
    assert figures["aes_asm_checked"] == 256
    assert figures["aes_asm_mismatch"] == 0
    # the assembly is the faster of the two (measured 3 088 vs 6 456 cycles a block)
    assert figures["aes128_block"] < figures["aes128_block_portable"]
    # src/hw/auth_eeprom.cpp on simavr's EEPROM: an image as `daftc keys eeprom` writes it, boot,
    # the reservation written slot by slot, a reboot, a torn slot, a torn key
    assert figures["eeprom_checked"] == 10
    assert figures["eeprom_failed"] == 0
    assert 0 < figures["aes128_block"] < figures["auth_tag_24"] <= figures["auth_open_24"]
    # one AES block for the 14-byte MAC input of a v2 command unit (the subkeys are precomputed)
    assert figures["aes128_block"] < figures["auth_open_command_unit_8"] < figures["auth_open_24"]
    assert figures["stack_unused_bytes"] > 0
    assert "done" in run.stdout


def test_make_cycles_runs_the_auth_bench_too() -> None:
    makefile = (FIRMWARE / "Makefile").read_text()
    rule = makefile.split("\ncycles:", 1)[1].split("\n\n", 1)[0]
    assert "auth_bench.elf" in rule
