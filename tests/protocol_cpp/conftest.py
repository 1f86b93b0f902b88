"""Fixtures for the C++ codec tests (helpers live in cpp_build.py)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
from cpp_build import CPP_TESTS, HOST_COMPILERS, SANITIZE, compile_cpp


@pytest.fixture(scope="session")
def cpp_build_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A per-session scratch directory for compiled test programs."""
    return tmp_path_factory.mktemp("protocol_cpp")


@pytest.fixture(scope="session")
def vector_runner(cpp_build_dir: Path) -> Callable[[str], Path]:
    """``vector_runner(compiler)``: protocol/cpp_tests/vector_runner.cpp built once per session
    with that host compiler, under ASan and UBSan."""
    built: dict[str, Path] = {}

    def get(compiler: str) -> Path:
        if compiler not in built:
            exe = cpp_build_dir / f"vector_runner-{compiler}"
            compile_cpp(HOST_COMPILERS[compiler], [CPP_TESTS / "vector_runner.cpp"], exe, *SANITIZE)
            built[compiler] = exe
        return built[compiler]

    return get
