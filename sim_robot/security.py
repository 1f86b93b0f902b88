"""The emulator's security model (issue 15; docs/security.md): keyed robots and a rogue
transmitter on the channel.

A scenario's ``auth:`` section keys the emulated robots (``keys: generate``: a fresh random key per
robot and run, held by the in-process gateway for the in-process host: :attr:`EmulatorSecurity.keys`;
or a key file, relative to the scenario); its ``rogue_transmitter:`` section puts a
:class:`sim_robot.rogue.RogueRadio` on the channel::

    auth: {keys: generate}
    rogue_transmitter:
      rate_hz: 50           # rogue units per second over the whole team (Poisson)
      kinds: [forged, replayed, reordered, bitflip]
      robots: [1, 2]        # the robots it attacks (default: all)
      start_s: 2.0          # quiet before (emulator time)
      seed: 7               # default: the scenario's seed
      uplink_rate_hz: 20    # rogue UPLINKs per second toward the gateway/host (default 0)

Each tick, after the genuine radio traffic, the rogue hears the tick's GROUP bodies and sends its
own (each a GROUP with one unit, no slot) to the robot its unit names, through that robot's
firmware seam (``dg_robot_group``); a unit is *accepted* when the robot's ``opened`` counter moves.
With ``uplink_rate_hz`` it also hears the robots' UPLINKs (the tick's TELEMETRY_V2 frames) and
sends forged, replayed, reordered and bit-flipped ones of its own, which the gateway (keyless)
relays to the host after the tick's genuine ones; the in-process host reports its verdict on
each (:meth:`EmulatorSecurity.host_verdict`, hooked in by host/link/secure.py), so a rogue
uplink the host used counts as accepted.
:meth:`EmulatorSecurity.summary` gives summary.json's ``security`` keys (``forged_rejected``,
``replayed_rejected``, ``accepted_forged``, over both directions) and the robots' own refusal
counters.  No key bytes
ever appear in what it returns or raises.
"""

from __future__ import annotations

import secrets
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import protocol
from host.link.auth import RobotKey
from protocol.framing import build_frame
from protocol.stream import FrameDecoder
from sim_robot import robot_auth
from sim_robot.errors import ParameterError
from sim_robot.rogue import KINDS, STATUS_AT, STATUS_MASK, RogueConfig, RogueRadio

MSG_TELEMETRY_V2 = 0x16  # protocol/radio_v2.py

__all__ = ["AuthSpec", "EmulatorSecurity", "RogueSpec"]


@dataclass(frozen=True)
class AuthSpec:
    """``auth:`` of a scenario: ``keys`` = "generate" or a key file path."""

    keys: str = "generate"


@dataclass(frozen=True)
class RogueSpec:
    """``rogue_transmitter:`` of a scenario."""

    rate_hz: float = 50.0
    kinds: tuple[str, ...] = KINDS
    robots: tuple[int, ...] | None = None  # None: the whole team
    start_s: float = 0.0
    seed: int | None = None
    uplink_rate_hz: float = 0.0  # forged uplinks toward the gateway/host (0: none)

    def __post_init__(self) -> None:
        RogueConfig(self.rate_hz, self.kinds, 0)  # range checks
        RogueConfig(self.uplink_rate_hz, self.kinds, 0)
        if self.start_s < 0:
            raise ParameterError(f"rogue_transmitter.start_s: {self.start_s} must be >= 0")


def load_keys(spec: AuthSpec, robots: Sequence[int], base: Path | None = None) -> dict[int, RobotKey]:
    """The emulated team's keys: fresh random ones, or a key file's (every robot needs one)."""
    if spec.keys == "generate":
        return {r: RobotKey(r, secrets.token_bytes(16)) for r in robots}
    from host.keys import team_keys

    path = Path(spec.keys)
    if not path.is_absolute() and base is not None:
        path = base / path
    return team_keys(path, robots)


class EmulatorSecurity:
    """Keys the gateway's robots and runs the rogue; see the module docstring."""

    def __init__(self, robots: Mapping[int, Any], keys: Mapping[int, RobotKey] | None,
                 rogue: RogueSpec | None, seed: int) -> None:
        self._natives = {r: robot.firmware.native for r, robot in robots.items()}
        self.keys: dict[int, RobotKey] = dict(keys) if keys is not None else {}
        if keys is not None:
            robot_auth.key_team(self._natives, keys)
        self.rogue: RogueRadio | None = None
        if rogue is not None:
            targets = list(rogue.robots) if rogue.robots is not None else sorted(self._natives)
            unknown = [r for r in targets if r not in self._natives]
            if unknown:
                raise ParameterError(f"rogue_transmitter.robots: {unknown} are not in the team")
            cfg = RogueConfig(rogue.rate_hz, rogue.kinds, rogue.seed if rogue.seed is not None else seed)
            self.rogue = RogueRadio(cfg, targets, rogue.start_s, rogue.uplink_rate_hz)
        self.unnamed = 0  # rogue units naming no team robot (a flipped robot byte)
        self.uplinks_dropped = 0  # rogue uplinks the gateway's own checks dropped (status bits)
        # the host's verdicts (host_verdict): genuine uplink payloads not yet judged (a replay
        # is byte for byte a genuine one: the first copy the host judges is the genuine one) and
        # the rogue's, with their kinds
        self.host_observed = False
        self._genuine: dict[bytes, int] = {}
        self._rogue_up: dict[bytes, deque[str]] = {}
        self._decoder = FrameDecoder()

    @property
    def keyed(self) -> bool:
        return bool(self.keys)

    def __repr__(self) -> str:
        return f"EmulatorSecurity(robots={sorted(self._natives)}, keyed={self.keyed})"

    def after_tick(self, t0_us: int, t1_us: int, deliveries: Sequence[tuple[int, int, bytes]],
                   out: bytes = b"") -> bytes:
        """The rogue's turn for the tick (t0, t1]: it hears the tick's genuine bodies, then its
        own bodies reach the robots they name (at the tick's end).  ``out``: the gateway's serial
        output of the tick (its genuine TELEMETRY_V2 frames are the uplinks the rogue heard).
        Returns the serial frames the gateway relays for the rogue's uplinks (b"": none)."""
        if self.rogue is None:
            return b""
        relayed = self._uplinks(t0_us, t1_us, out) if self.rogue.forges_uplinks else b""
        heard: set[bytes] = set()  # a GROUP reaches every robot: one delivery each
        for _, _, body in deliveries:
            b = bytes(body)
            if b not in heard:
                heard.add(b)
                self.rogue.overhear(b)
        ms = t1_us // 1000
        for inj in self.rogue.emit(t0_us * 1e-6, t1_us * 1e-6):
            native = self._natives.get(inj.robot)
            if native is None:
                self.unnamed += 1
                self.rogue.score(inj, False)
                continue
            before = robot_auth.auth_counters(native)["opened"]
            robot_auth.group(native, inj.body, ms)
            self.rogue.score(inj, robot_auth.auth_counters(native)["opened"] > before)
        return relayed

    def _uplinks(self, t0_us: int, t1_us: int, out: bytes) -> bytes:
        assert self.rogue is not None
        for m in self._decoder.feed(out):
            if isinstance(m, protocol.messages.TelemetryV2):
                payload = m.pack()
                self.rogue.overhear_uplink(payload)
                if self.host_observed:
                    self._genuine[payload] = self._genuine.get(payload, 0) + 1
        frames = []
        for inj in self.rogue.emit_uplinks(t0_us * 1e-6, t1_us * 1e-6):
            if inj.payload[STATUS_AT] & ~STATUS_MASK:  # the gateway's range check drops it
                self.uplinks_dropped += 1
                self.rogue.score_uplink(inj.kind, False)
                continue
            frames.append(build_frame(protocol.PROTOCOL_VERSION, MSG_TELEMETRY_V2, inj.payload))
            if self.host_observed:
                self._rogue_up.setdefault(inj.payload, deque()).append(inj.kind)
            else:  # nobody reports a verdict (a host in another process): counted as sent only
                self.rogue.uplink_counts.sent[inj.kind] += 1
        return b"".join(frames)

    def host_verdict(self, payload: bytes, accepted: bool) -> None:
        """The in-process host's verdict on one TELEMETRY_V2 payload (host/link/secure.py):
        a rogue uplink it accepted is ``accepted_forged``.  Call :meth:`observe_host` first."""
        p = bytes(payload)
        n = self._genuine.get(p, 0)
        if n > 0:  # the genuine copy (the rogue only replays what it heard)
            if n == 1:
                del self._genuine[p]
            else:
                self._genuine[p] = n - 1
            return
        kinds = self._rogue_up.get(p)
        if kinds and self.rogue is not None:
            self.rogue.score_uplink(kinds.popleft(), accepted)
            if not kinds:
                del self._rogue_up[p]

    def observe_host(self) -> None:
        """The host in this process will report its verdicts (:meth:`host_verdict`)."""
        self.host_observed = True

    def summary(self) -> dict[str, Any]:
        """summary.json's ``security`` (emulator side): the rogue's score, and per robot its own
        refusal counters (no key material)."""
        out: dict[str, Any] = {"source": "emulator", "keyed": self.keyed}
        if self.rogue is not None:
            out.update(self.rogue.summary())
            out["rogue_unnamed"] = self.unnamed
            out["rogue_uplinks_dropped_by_gateway"] = self.uplinks_dropped
        else:
            out.update({"forged_rejected": 0, "replayed_rejected": 0, "accepted_forged": 0})
        per_robot = {}
        for r, native in sorted(self._natives.items()):
            c = robot_auth.auth_counters(native)
            per_robot[str(r)] = {k: c[k] for k in ("opened", "bad_tag", "replayed", "too_short",
                                                  "unreserved", "v1_refused", "auth_refused")}
            per_robot[str(r)]["bad_bodies"] = native.counters()["bad"]  # malformed / out of range
        out["robots"] = per_robot
        return out
