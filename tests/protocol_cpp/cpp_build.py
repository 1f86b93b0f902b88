"""Helpers for the C++ codec tests: compiling the small programs in protocol/cpp_tests/.

Every compile uses warnings-as-errors; a compiler that is missing or a warning fails the test
(the compilers are part of the project's system requirements, installed by the root `run`).
"""

from __future__ import annotations

import subprocess
from collections.abc import Sequence
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CPP_DIR = ROOT / "protocol" / "cpp"
CPP_TESTS = ROOT / "protocol" / "cpp_tests"
FUZZ_DIR = ROOT / "protocol" / "fuzz"

WARNINGS = ("-Wall", "-Wextra", "-Werror")
#: host compilers and the flags every host build uses (C++11, pedantic)
HOST_COMPILERS = {
    "g++": ("g++", "-std=c++11", "-pedantic", *WARNINGS),
    "clang++": ("clang++", "-std=c++11", "-pedantic", *WARNINGS),
}
#: the firmware's compiler and flags
AVR_COMPILER = ("avr-g++", "-mmcu=atmega328p", "-Os", "-std=gnu++11", *WARNINGS)
#: ASan + UBSan for host programs that run (any report aborts the program)
SANITIZE = ("-g", "-O1", "-fsanitize=address,undefined", "-fno-sanitize-recover=all")


def compile_cpp(
    command: Sequence[str], sources: Sequence[Path], output: Path, *extra: str, header_dir: Path = CPP_DIR
) -> None:
    """Compile (or compile-and-link) ``sources`` to ``output``; fail the test with the diagnostics.

    ``header_dir`` is where daftc_protocol.h is taken from (a generated test header, say).
    """
    args = [*command, f"-I{header_dir}", f"-I{CPP_TESTS}", *extra, *map(str, sources), "-o", str(output)]
    proc = subprocess.run(args, capture_output=True, text=True, check=False)
    if proc.returncode != 0 or proc.stderr.strip():
        pytest.fail(f"{' '.join(args)}\nexit {proc.returncode}\n{proc.stdout}{proc.stderr}")
