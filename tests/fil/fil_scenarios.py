"""Scripts shared by the FIL tests: the host side of a session (from sim_robot.fil)."""

from __future__ import annotations

from sim_robot.fil import command, config, hello, session

__all__ = ["command", "config", "hello", "session"]
