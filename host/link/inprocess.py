"""``sim://SCENARIO[?seed=N]``: the emulator (sim_robot) inside the host's own process.

No OS device: bytes go straight to the emulated gateway.  The emulator's time
moves only when :meth:`InProcessTransport.advance` is called; the mission
registers it on its :class:`~host.runtime.clock.SimClock`, so host and
emulator run in lockstep, deterministically for a given seed.  SCENARIO is a
shipped scenario name (``partial_fault``, ``severe_fault``, ``fault_free``,
``lossy_link``) or a path to a scenario file.
"""

from __future__ import annotations

from typing import Any
from urllib.parse import parse_qs

from host.link.errors import TransportError
from host.link.transport import Transport


class InProcessTransport(Transport):
    def __init__(self, url: str, **_: Any) -> None:
        super().__init__(url)
        from sim_robot.endpoints import InProcessEndpoint
        from sim_robot.errors import SimRobotError
        from sim_robot.scenario import load_scenario

        rest = url.partition("://")[2]
        name, _, query = rest.partition("?")
        if not name:
            raise TransportError(f"{url}: sim:// needs a scenario, e.g. sim://partial_fault")
        params = parse_qs(query)
        unknown = set(params) - {"seed"}
        if unknown:
            raise TransportError(f"{url}: unknown parameter(s) {sorted(unknown)}; only seed=N is known")
        try:
            seed = int(params["seed"][0]) if "seed" in params else None
        except ValueError:
            raise TransportError(f"{url}: seed must be an integer") from None
        try:
            self.scenario = load_scenario(name)
            self.gateway = self.scenario.gateway(policy="explicit", seed=seed)
        except SimRobotError as exc:
            raise TransportError(f"{url}: {exc}") from exc
        self._endpoint = InProcessEndpoint(self.gateway)

    def advance(self, dt: float) -> None:
        """Run the emulator for ``dt`` seconds of simulated time."""
        self._endpoint.advance(dt)

    def advance_to(self, t: float) -> None:
        """Run every emulator tick that completes by ``t`` seconds of simulated time."""
        self._endpoint.advance_to(t)

    def _write_internal(self, data: bytes) -> None:
        self._endpoint.write(data)

    def _read_internal(self, timeout: float) -> bytes:
        return self._endpoint.read()

    def _close_internal(self) -> None:
        self._endpoint.close()
