"""What the tests of `daftc agent` processes share: a free localhost port, an agent process, and
the mark for tests that need the Zenoh backend (imported by the test modules of this folder)."""

from __future__ import annotations

import importlib.util
import socket
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

needs_zenoh = pytest.mark.skipif(importlib.util.find_spec("zenoh") is None,
                                 reason="eclipse-zenoh is not installed (pip install '.[zenoh]')")


def free_port() -> int:
    """A TCP port on 127.0.0.1 nobody listens on (now)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def agent_process(*args: str) -> subprocess.Popen[str]:
    """`daftc agent ARGS` in its own process, from the repository's root, its output piped."""
    return subprocess.Popen([sys.executable, "-m", "host.cli", "agent", *args], cwd=ROOT, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
