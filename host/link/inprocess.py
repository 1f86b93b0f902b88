"""``sim://SCENARIO[?seed=N][&clock=host]``: the emulator (sim_robot) inside the host's own process.

No OS device: bytes go straight to the emulated gateway.  By default the emulator's time
moves only when :meth:`InProcessTransport.advance` is called; the mission registers it on
its :class:`~host.runtime.clock.SimClock`, so host and emulator run in lockstep,
deterministically for a given seed.  SCENARIO is a shipped scenario name (``partial_fault``,
``severe_fault``, ``fault_free``, ``lossy_link``) or a path to a scenario file.

``gateway=K`` opens gateway K of a multi-gateway scenario (sim_robot/multi.py: several gateways,
each with its robots on its own channel, one team); the ports of one scenario and seed open at
once share its gateways, and a reopen reaches the same gateway (which resets, like a board whose
port opens).  Its unplugged stretches (``MultiWorld.unplug``) fail reads, writes and opens.

``clock=host`` gives the gateway's ``host`` tick policy instead, the one ``daftc sim``
serves over a pty or socket: a gateway tick runs when the host's COMMANDs for it have
arrived (protocol/README.md, "Lockstep over a stream").  That transport has no
``advance``, so the mission treats it like a stream and waits for each tick's LINK_STATS:
the stream lockstep, deterministic and in one thread (the tests use it behind
``hostile:``).
"""

from __future__ import annotations

from typing import Any
from urllib.parse import parse_qs

from host.link.errors import LinkLostError, TransportError
from host.link.transport import Transport

_CLOCKS = ("sim", "host")


def parse_sim_url(url: str) -> tuple[str, int | None, str]:
    """``sim://NAME?seed=N&clock=sim|host`` -> (scenario, seed, clock); TransportError names the key."""
    rest = url.partition("://")[2]
    name, _, query = rest.partition("?")
    if not name:
        raise TransportError(f"{url}: sim:// needs a scenario, e.g. sim://partial_fault")
    params = parse_qs(query, keep_blank_values=True)
    unknown = set(params) - {"seed", "clock", "gateway"}
    if unknown:
        raise TransportError(f"{url}: unknown parameter(s) {sorted(unknown)}; known: seed=N, clock=sim|host, "
                             "gateway=K")
    try:
        seed = int(params["seed"][0]) if "seed" in params else None
    except ValueError:
        raise TransportError(f"{url}: seed must be an integer") from None
    clock = params["clock"][0] if "clock" in params else "sim"
    if clock not in _CLOCKS:
        raise TransportError(f"{url}: clock must be sim or host, got {clock!r}")
    return name, seed, clock


def sim_gateway(url: str) -> int | None:
    """``gateway=K`` of a sim:// URL (None: a one-gateway scenario); TransportError if not a number."""
    params = parse_qs(url.partition("://")[2].partition("?")[2], keep_blank_values=True)
    if "gateway" not in params:
        return None
    try:
        k = int(params["gateway"][0])
    except ValueError:
        raise TransportError(f"{url}: gateway must be an integer (0, 1, ...)") from None
    if k < 0:
        raise TransportError(f"{url}: gateway must be >= 0")
    return k


class _InProcess(Transport):
    def __init__(self, url: str, policy: str) -> None:
        super().__init__(url)
        from sim_robot.endpoints import InProcessEndpoint
        from sim_robot.errors import SimRobotError
        from sim_robot.scenario import load_scenario

        name, seed, _ = parse_sim_url(url)
        self._index = sim_gateway(url)
        self._world: Any = None
        try:
            if self._index is None:
                self.scenario = load_scenario(name)
                self.gateway = self.scenario.gateway(policy=policy, seed=seed)  # type: ignore[arg-type]
            else:
                from sim_robot.multi import world

                self._world = found = world(name, seed, policy)
                if found.unplugged(self._index):
                    raise TransportError(f"{url}: [Errno 2] No such file or directory (unplugged)")
                self.gateway = found.open(self._index)
                self.scenario = found.scenario.parts[self._index].scenario
        except SimRobotError as exc:
            raise TransportError(f"{url}: {exc}") from exc
        self._endpoint = InProcessEndpoint(self.gateway)

    def _unplugged(self) -> bool:
        return self._world is not None and self._world.unplugged(self._index)

    def _write_internal(self, data: bytes) -> None:
        if self._unplugged():
            raise LinkLostError(f"{self.url}: write failed: [Errno 5] Input/output error (unplugged)")
        self._endpoint.write(data)

    def _read_internal(self, timeout: float) -> bytes:
        if self._unplugged():
            raise LinkLostError(f"{self.url}: read failed: [Errno 5] Input/output error (unplugged)")
        return self._endpoint.read()

    def _close_internal(self) -> None:
        self._endpoint.close()
        if self._world is not None:
            self._world.close(self._index)

    def release(self) -> None:
        """The run is over: a multi-gateway world is not shared with the next open (sim_robot/multi.py)."""
        if self._world is not None:
            self._world.release()


class InProcessTransport(_InProcess):
    """The emulator on the host's simulated clock (the gateway's ``explicit`` policy)."""

    def __init__(self, url: str, **_: Any) -> None:
        super().__init__(url, "explicit")

    def advance(self, dt: float) -> None:
        """Run the emulator for ``dt`` seconds of simulated time."""
        self._endpoint.advance(dt)

    def advance_to(self, t: float) -> None:
        """Run every emulator tick that completes by ``t`` seconds of simulated time."""
        self._endpoint.advance_to(t)


class HostClockTransport(_InProcess):
    """The emulator ticking on the host's COMMANDs (the gateway's ``host`` policy), like a stream."""

    def __init__(self, url: str, **_: Any) -> None:
        super().__init__(url, "host")


def open_sim(url: str, **kwargs: Any) -> Transport:
    """The sim:// backend: :class:`InProcessTransport`, or :class:`HostClockTransport` for clock=host."""
    _, _, clock = parse_sim_url(url)
    return HostClockTransport(url, **kwargs) if clock == "host" else InProcessTransport(url, **kwargs)
