"""Helpers for the firmware tests: running `make -C firmware <target>` and the host test binary.

The toolchains (gcc-avr, avr-libc, arduino-core-avr, simavr, clang with libFuzzer) are system
requirements installed by the root `run`; a missing one fails the tests that need it.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
FIRMWARE = ROOT / "firmware"
BUILD = FIRMWARE / "build"
HOST_TESTS = BUILD / "host" / "firmware_tests"
FUZZER = BUILD / "fuzz" / "fuzz_gateway_serial"
TEST_DECL = re.compile(r"^TEST\((\w+)\)", re.MULTILINE)


def make(*targets: str, timeout: float = 600.0) -> subprocess.CompletedProcess[str]:
    """Runs make in firmware/ and returns the finished process (check its returncode)."""
    return subprocess.run(
        ["make", "-C", str(FIRMWARE), "--no-print-directory", *targets],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def declared_tests() -> list[str]:
    """Names of every TEST(name) in firmware/tests/*.cpp, in file order."""
    names: list[str] = []
    for src in sorted((FIRMWARE / "tests").glob("test_*.cpp")):
        names.extend(TEST_DECL.findall(src.read_text()))
    return names


def parse_metrics(stdout: str) -> dict[str, dict[str, float]]:
    """`METRIC test key value` lines -> {test: {key: value}}."""
    out: dict[str, dict[str, float]] = {}
    for line in stdout.splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[0] == "METRIC":
            out.setdefault(parts[1], {})[parts[2]] = float(parts[3])
    return out
