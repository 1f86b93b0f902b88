"""Fixtures for the firmware tests: the host unit-test binary is built once per session."""

from __future__ import annotations

from pathlib import Path

import pytest
from fw_build import HOST_TESTS, make


@pytest.fixture(scope="session")
def host_tests() -> Path:
    """firmware/build/host/firmware_tests, built with g++ -Wall -Wextra -Werror, ASan, UBSan."""
    proc = make("build/host/firmware_tests")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert HOST_TESTS.exists()
    return HOST_TESTS
