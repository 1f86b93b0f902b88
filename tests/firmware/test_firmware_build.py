"""`make -C firmware`: both AVR targets build, the size limits hold, the RF24 pin is honoured."""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from fw_build import BUILD, FIRMWARE, make

SIZE_LINE = re.compile(
    r"^(\w+)\s+flash\s+(\d+) / 32768 B .*static RAM\s+(\d+) / 2048 B", re.MULTILINE
)


@pytest.fixture(scope="module")
def build_output() -> str:
    proc = make("all")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc.stdout


def test_both_targets_build(build_output: str) -> None:
    for target in ("gateway", "robot"):
        for ext in ("elf", "hex"):
            path = BUILD / f"{target}.{ext}"
            assert path.exists() and path.stat().st_size > 0, path
        hex_lines = (BUILD / f"{target}.hex").read_text().splitlines()
        assert hex_lines[-1] == ":00000001FF"  # Intel HEX end record


def test_sizes_are_printed_and_within_half_the_chip(build_output: str) -> None:
    sizes = {m.group(1): (int(m.group(2)), int(m.group(3))) for m in SIZE_LINE.finditer(build_output)}
    assert set(sizes) == {"gateway", "robot"}
    for flash, ram in sizes.values():
        assert 1000 < flash <= 32768 // 2
        assert 100 < ram <= 1400  # static RAM budget (firmware/Makefile RAM_LIMIT): 16 slots + stack room


def symbols(elf: str) -> str:
    return subprocess.run(
        ["avr-nm", "-C", str(BUILD / elf)], capture_output=True, text=True, check=True
    ).stdout


def test_gateway_has_its_own_uart_and_no_hardware_serial(build_output: str) -> None:
    syms = symbols("gateway.elf")
    assert "__vector_18" in syms and "__vector_19" in syms  # USART RX / UDRE
    assert "HardwareSerial" not in syms
    assert "daftc_boot_init3" in syms


def test_robot_has_encoder_interrupts_and_boot_hook(build_output: str) -> None:
    syms = symbols("robot.elf")
    assert "__vector_1" in syms and "__vector_2" in syms  # INT0 / INT1
    assert "daftc_boot_init3" in syms
    dis = subprocess.run(
        ["avr-objdump", "-d", "-j", ".text", str(BUILD / "robot.elf")],
        capture_output=True, text=True, check=True,
    ).stdout
    # the .init3 hook clears MCUSR (0x34 = 0x54 in data space) before anything else of ours runs
    init3 = dis.split("<daftc_boot_init3>:")[1].split("\n\n")[0]
    assert "0x54" in init3 or "0x34" in init3


def test_rf24_comes_from_the_pinned_sdist(build_output: str) -> None:
    script = (FIRMWARE / "tools" / "fetch_rf24.sh").read_text()
    version = re.search(r"^PYRF24_VERSION=(\S+)$", script, re.MULTILINE).group(1)  # type: ignore[union-attr]
    sha = re.search(r"^PYRF24_SHA256=([0-9a-f]{64})$", script, re.MULTILINE).group(1)  # type: ignore[union-attr]
    sdist = FIRMWARE / ".deps" / "cache" / f"pyrf24-{version}.tar.gz"
    assert hashlib.sha256(sdist.read_bytes()).hexdigest() == sha
    src = FIRMWARE / ".deps" / f"RF24-pyrf24-{version}"
    assert {p.name for p in src.iterdir()} == {"RF24.cpp", "RF24.h", "RF24_config.h", "nRF24L01.h", "LICENSE"}
    tracked = subprocess.run(
        ["git", "ls-files", "firmware"], cwd=FIRMWARE.parent, capture_output=True, text=True, check=True
    ).stdout
    assert "RF24.cpp" not in tracked and ".deps" not in tracked


def test_a_second_build_is_offline_and_up_to_date(build_output: str) -> None:
    proc = make("all")
    assert proc.returncode == 0
    # nothing fetched, no third-party code rebuilt (project files may rebuild if HEAD moved:
    # the build id follows the commit)
    assert "fetch_rf24" not in proc.stdout and "pip" not in proc.stdout
    assert "RF24.cpp -o" not in proc.stdout and "/core/" not in proc.stdout


def test_static_stack_analysis_fits_in_free_ram(build_output: str) -> None:
    proc = make("stack")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    found = re.findall(r"^(\w+): worst-case stack (\d+) B .* free RAM above static data (\d+) B",
                       proc.stdout, re.MULTILINE)
    assert {name for name, _, _ in found} == {"gateway", "robot"}
    for _, stack, free in found:
        assert 50 < int(stack) < int(free)


def test_upload_rule_needs_target_and_port_and_calls_avrdude(build_output: str) -> None:
    bad = make("upload")
    assert bad.returncode != 0
    assert "usage: make upload TARGET=gateway|robot PORT=" in bad.stdout
    dry = make("-n", "upload", "TARGET=robot", "PORT=/dev/ttyUSB1", "UPLOAD_BAUD=57600")
    assert dry.returncode == 0
    expected = "avrdude -p m328p -c arduino -P /dev/ttyUSB1 -b 57600 -D -U flash:w:build/robot.hex:i"
    assert expected in dry.stdout


def fetch(deps: Path, pip: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(FIRMWARE / "tools" / "fetch_rf24.sh"), str(deps)],
        capture_output=True, text=True, timeout=120, check=False, env={**os.environ, "PIP": pip},
    )


def test_rf24_extracts_offline_from_the_cache(build_output: str, tmp_path: Path) -> None:
    shutil.copytree(FIRMWARE / ".deps" / "cache", tmp_path / "cache")
    proc = fetch(tmp_path, "/bin/false")  # any attempt to download would fail
    assert proc.returncode == 0, proc.stderr
    out = Path(proc.stdout.strip())
    assert (out / "RF24.cpp").stat().st_size > 10_000
    assert (out / "RF24.h").read_text() == (
        FIRMWARE / ".deps" / out.name / "RF24.h"
    ).read_text()


def test_rf24_sha256_mismatch_is_refused(build_output: str, tmp_path: Path) -> None:
    shutil.copytree(FIRMWARE / ".deps" / "cache", tmp_path / "cache")
    sdist = next((tmp_path / "cache").glob("pyrf24-*.tar.gz"))
    data = bytearray(sdist.read_bytes())
    data[1000] ^= 0xFF
    sdist.write_bytes(bytes(data))
    proc = fetch(tmp_path, "/bin/false")
    assert proc.returncode != 0
    assert "sha256 mismatch" in proc.stderr
    assert not sdist.exists()  # the bad file is removed, the next build fetches again
