"""The errors sim_robot raises on purpose.

All derive from :class:`protocol.errors.DaftcError` (see protocol/errors.py)::

    DaftcError
    └── SimRobotError            anything the emulator refuses
        ├── ParameterError       a physical, sensor or radio parameter is out of its domain
        ├── ScenarioError        a scenario file is malformed; names the key and the line
        └── EndpointError        an endpoint cannot be opened or parsed (bad --port, pty failure)

Bytes the host sends are never a reason to raise: the gateway counts bad frames
(see :mod:`sim_robot.gateway`).
"""

from __future__ import annotations

from protocol.errors import DaftcError


class SimRobotError(DaftcError):
    """Root of the emulator's errors."""


class ParameterError(SimRobotError):
    """A model parameter is outside its physical domain (e.g. a negative resistance)."""


class ScenarioError(SimRobotError):
    """A scenario file is malformed.

    ``key`` is the dotted path of the offending key (e.g. ``robots[1].faults[0].theta``),
    ``line`` its 1-based line in ``source`` (0 when unknown).
    """

    def __init__(self, source: str, key: str, line: int, detail: str) -> None:
        self.source = source
        self.key = key
        self.line = line
        self.detail = detail
        where = f"{source}:{line}" if line else source
        super().__init__(f"{where}: {key}: {detail}")


class EndpointError(SimRobotError):
    """An endpoint specification is invalid or the OS refused to open it."""
