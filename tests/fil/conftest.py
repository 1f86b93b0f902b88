"""Fixtures for the firmware-in-the-loop tests: the firmware and the harness are built once."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _make(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["make", *args], cwd=ROOT, capture_output=True, text=True, check=False)


@pytest.fixture(scope="session")
def fil_built() -> None:
    """firmware/build/{gateway,robot}.elf (make -C firmware) and the harness (make -C firmware/simavr)."""
    fw = _make("-C", "firmware")
    assert fw.returncode == 0, fw.stdout + fw.stderr
    h = _make("-C", "firmware/simavr")
    assert h.returncode == 0, h.stdout + h.stderr
