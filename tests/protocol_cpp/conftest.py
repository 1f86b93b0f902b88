"""Fixtures for the C++ codec tests (helpers live in cpp_build.py)."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def cpp_build_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A per-session scratch directory for compiled test programs."""
    return tmp_path_factory.mktemp("protocol_cpp")
