"""The Zenoh backend of the team bus (``team_bus.backend: zenoh``; eclipse-zenoh, optional:
``pip install '.[zenoh]'``).

The semantics are host.team.bus.TeamBus's (the contract suite tests/team_bus/ runs on this backend
too); this module only moves messages.  Key expressions, under ``key_prefix`` (default
``daftc/team``)::

    PREFIX/error/SENDER     one ErrorMessage e_i            (SENDER: the robot id, decimal)
    PREFIX/status/SENDER    one StatusMessage ζ_i, NR_i
    PREFIX/batch/ORIGIN     one ErrorBatch (ORIGIN: the publishing bus, 16 hex digits)

Every payload is host.team.bus.wrap's envelope (origin, sequence number) around the message's
fixed binary form (host.team.messages.encode_message), so it is deterministic and a float arrives
bit for bit.  Each bus subscribes to ``PREFIX/**`` and receives its own publications too (Zenoh's
local delivery): ``deliver`` waits (a threading.Condition, at most ``deliver_timeout_s``) until
every message this bus published has come back, then applies, in (origin, sequence) order,
everything received so far.  In one process that is the in-process bus's behaviour, message for
message; messages of another process that have not arrived yet are applied at a later deliver
(their sample time says how old they are).  A deliver that times out is counted in
``deliver_timeouts`` and applies what it has.

Zenoh's callbacks run on its own threads; they only decode and queue (TeamBus.receive_raw, under a
lock) and never raise: a bad payload is counted.

Topology (the lab config's ``team_bus`` section, host.team.bus_registry.TeamBusConfig):

* ``mode: peer`` (default): the session listens on ``listen`` (default tcp/127.0.0.1:0, localhost
  only) and finds the other peers on this host by multicast scouting on the loopback interface;
  with ``connect`` endpoints it connects to them instead of scouting.
* ``mode: client`` with ``connect: [tcp/ROUTER:7447]``: through a Zenoh router (zenohd), for agents
  on other hosts.

Each bus also declares a liveliness token ``PREFIX/bus/ORIGIN``; :meth:`ZenohBus.wait_peers` waits
until the tokens of n other buses are seen (their subscriptions are declared before their token).
A bus that closes first puts a goodbye on ``PREFIX/bye/ORIGIN``; a peer whose token goes without
one (its process crashed or was killed) is counted in ``peers_lost`` (``peers_left_at``: when, on
this bus's clock), which host.agent.gateway_group makes a reason the mission is not completed.

Latency (wall clock; docs/architecture.md, "Wall clock: where a neighbour's age comes from"):
publishers are ``express`` (sent at once, never held for batching), with congestion control
``DROP`` (a tick never blocks on a slow peer) except in lockstep, where a lost message would stall
the clock marks (``BLOCK``).  Zenoh's rx/acc/tx/net runtimes hand over to its app runtime's one
worker thread (``ZENOH_RUNTIME``, unless the environment sets it): fewer threads competing with the
agents' thread.  ``trace=True`` records (sample time, wall time) of every put and every message
received from another process (``trace_tx``, ``trace_rx``): the stages of a message's age.

Lockstep across processes (``lockstep_peers`` > 0: a team split over processes, host.agent): at
each ``deliver`` the bus first publishes a clock mark on ``PREFIX/clock/ORIGIN`` (its clock's now,
simulated time, and the sequence number of the newest message it published), then waits until
every live peer bus (by liveliness token) has marked the same time and every message a mark covers
has arrived; it applies exactly the messages the marks cover (a peer's later ones wait for the next
deliver), ordered by sender row then sequence number: what one process with all the agents applies,
whatever the network's timing.  So a split mission computes what the whole one does, bit for bit
(tests/agent).  A peer whose token disappears (its process ended) is no longer waited for; one that
hangs costs ``deliver_timeout_s`` per deliver (counted in ``deliver_timeouts``) and is then reported
by the silence watch (host.team.bus).  Call :meth:`ZenohBus.wait_peers` before the first tick.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import struct
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from typing import Any

#: Zenoh's runtimes (rx, acc, tx, net) hand their work over to the app runtime's one worker thread
#: (module docstring, "Latency"), unless the environment says otherwise; read once, when Zenoh starts
ZENOH_RUNTIME = "(rx: (handover: app), acc: (handover: app), tx: (handover: app), net: (handover: app))"
os.environ.setdefault("ZENOH_RUNTIME", ZENOH_RUNTIME)

import zenoh  # noqa: E402

from host.errors import BusError  # noqa: E402
from host.team.bus import DEFAULT_SILENCE_S, Stamped, TeamBus, wrap  # noqa: E402
from host.team.messages import AgentMessage, ErrorBatch, ErrorMessage, StatusMessage  # noqa: E402

log = logging.getLogger(__name__)

DEFAULT_LISTEN = ("tcp/127.0.0.1:0",)

#: a clock mark: magic, version, origin (u64), the bus time (f64, s), the newest sequence number (u64)
CLOCK_MARK = struct.Struct("<2sBQdQ")
CLOCK_MAGIC = b"DC"
#: goodbye, put on PREFIX/bye/ORIGIN when a bus closes (before its liveliness token goes): magic,
#: version, origin (u64); a peer whose token goes without it is counted lost (``peers_lost``)
BYE = struct.Struct("<2sBQ")
BYE_MAGIC = b"DY"


def zenoh_config(mode: str, connect: Sequence[str], listen: Sequence[str]) -> zenoh.Config:
    """The zenoh.Config of a team-bus session (module docstring, Topology)."""
    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(mode))
    if mode == "peer":
        c.insert_json5("listen/endpoints", json.dumps(list(listen or DEFAULT_LISTEN)))
        scout = not connect
        c.insert_json5("scouting/multicast/enabled", json.dumps(scout))
        if scout:
            c.insert_json5("scouting/multicast/interface", json.dumps("lo"))
    else:
        c.insert_json5("listen/endpoints", json.dumps(list(listen)))
        c.insert_json5("scouting/multicast/enabled", "false")
    if connect:
        c.insert_json5("connect/endpoints", json.dumps(list(connect)))
    return c


class ZenohBus(TeamBus):
    """TeamBus over a Zenoh session (module docstring).  ``origin``: this bus's id in the
    envelopes, from the session's Zenoh id (unique per session)."""

    backend = "zenoh"

    def __init__(self, subscribers: Iterable[int], *, clock: Callable[[], float] | None = None,
                 mode: str = "peer", connect: Sequence[str] = (), listen: Sequence[str] = (),
                 key_prefix: str = "daftc/team", deliver_timeout_s: float = 1.0,
                 silence_after: float | None = DEFAULT_SILENCE_S, lockstep_peers: int = 0,
                 trace: bool = False, express: bool = True) -> None:
        super().__init__(subscribers, clock=clock, silence_after=silence_after)
        if lockstep_peers < 0:
            raise BusError(f"zenoh team bus: lockstep_peers must be >= 0, got {lockstep_peers}")
        self.lockstep_peers = lockstep_peers
        self._marks: dict[int, dict[float, int]] = {}  # peer origin -> {bus time: its newest seq then}
        self.bad_marks = 0  # clock marks that were not one valid mark
        if mode not in ("peer", "client"):
            raise BusError(f"zenoh team bus: mode must be peer or client, got {mode!r}")
        self.prefix = key_prefix
        self._clock_prefix = f"{key_prefix}/clock/"
        self._bye_prefix = f"{key_prefix}/bye/"
        self.deliver_timeout_s = deliver_timeout_s
        self.deliver_timeouts = 0
        self._cond = threading.Condition(self._rx_lock)
        self._inbox: list[tuple[int, int, AgentMessage]] = []
        self._sent = 0  # the sequence number of the newest message published here
        self._echoed = 0  # ... of the newest of them received back
        self._peers: set[str] = set()
        self._left: dict[int, float] = {}  # peer origin -> the bus clock when its token went (NaN: no clock)
        self._bye: set[int] = set()  # peer origins that said goodbye (closed their bus) before going
        self.bad_byes = 0
        #: with ``trace``: (sample time, wall time.time()) of every put here / every message received
        #: from another process (when its Zenoh callback queued it): the stages of a message's age
        self.trace_tx: list[tuple[float, float]] | None = [] if trace else None
        self.trace_rx: list[tuple[float, float]] | None = [] if trace else None
        # QoS (module docstring, "Latency"): express (never batched), and in lockstep BLOCK (a
        # message lost would stall the lockstep), else DROP (a late tick must not wait for a peer)
        self._qos = {"express": express, "congestion_control": zenoh.CongestionControl.BLOCK
                     if lockstep_peers else zenoh.CongestionControl.DROP}
        try:
            self._session = zenoh.open(zenoh_config(mode, connect, listen))
        except zenoh.ZError as exc:
            raise BusError(f"zenoh team bus: cannot open a {mode} session "
                           f"(connect {list(connect)}, listen {list(listen) or list(DEFAULT_LISTEN)}): {exc}"
                           ) from exc
        self.origin = int(str(self._session.zid()), 16) & (2**64 - 1)
        self._publishers: dict[str, Any] = {}
        try:
            self._sub = self._session.declare_subscriber(f"{key_prefix}/**", self._on_sample)
            me = f"{key_prefix}/bus/{self.origin:016x}"
            self._live_sub = self._session.liveliness().declare_subscriber(
                f"{key_prefix}/bus/*", self._on_liveliness, history=True)
            self._token = self._session.liveliness().declare_token(me)
        except zenoh.ZError as exc:
            self._session.close()
            raise BusError(f"zenoh team bus: cannot subscribe under {key_prefix!r}: {exc}") from exc
        self._me = me

    @classmethod
    def from_config(cls, cfg: Any, subscribers: Iterable[int], *,
                    clock: Callable[[], float] | None = None, **options: Any) -> ZenohBus:
        options.setdefault("lockstep_peers", getattr(cfg, "lockstep_peers", 0))
        return cls(subscribers, clock=clock, mode=cfg.mode, connect=cfg.connect, listen=cfg.listen,
                   key_prefix=cfg.key_prefix, deliver_timeout_s=cfg.deliver_timeout_s,
                   silence_after=cfg.silence_after_s or None, **options)

    # -- Zenoh's threads --------------------------------------------------------------------------------

    def _on_sample(self, sample: Any) -> None:
        try:
            payload = sample.payload.to_bytes()
            key = str(sample.key_expr)
            clock = key.startswith(self._clock_prefix)
        except Exception:  # a callback must never raise into Zenoh
            with self._rx_lock:
                self.bad_payload += 1
            return
        if clock:
            self._on_clock(payload)
        elif key.startswith(self._bye_prefix):
            self._on_bye(payload)
        else:
            self.receive_raw(payload)

    def _on_clock(self, payload: bytes) -> None:
        with self._cond:
            self._cond.notify_all()
            try:
                magic, version, origin, t, seq = CLOCK_MARK.unpack(payload)
            except struct.error:
                self.bad_marks += 1
                return
            if magic != CLOCK_MAGIC or version != 1 or not math.isfinite(t):
                self.bad_marks += 1
                return
            if origin != self.origin:
                self._marks.setdefault(origin, {})[t] = seq

    def _on_bye(self, payload: bytes) -> None:
        with self._cond:
            try:
                magic, version, origin = BYE.unpack(payload)
            except struct.error:
                self.bad_byes += 1
                return
            if magic != BYE_MAGIC or version != 1:
                self.bad_byes += 1
                return
            self._bye.add(origin)

    @property
    def peers_left_at(self) -> list[float]:
        """The bus clock's times at which a peer bus went without saying goodbye (its process
        crashed or was killed: its liveliness token went, no ``bye``), in time order."""
        with self._cond:
            return sorted(t for o, t in self._left.items() if o not in self._bye)

    @property
    def peers_lost(self) -> int:
        """How many peer buses went without saying goodbye (:attr:`peers_left_at`)."""
        return len(self.peers_left_at)

    def _on_liveliness(self, sample: Any) -> None:
        key = str(sample.key_expr)
        with self._cond:
            if key == getattr(self, "_me", None) or key.endswith(f"/{self.origin:016x}"):
                return
            if sample.kind == zenoh.SampleKind.PUT:
                self._peers.add(key)
            else:
                if key in self._peers:
                    with contextlib.suppress(ValueError):
                        self._left[int(key.rsplit("/", 1)[1], 16)] = (
                            math.nan if self._clock is None else float(self._clock()))
                self._peers.discard(key)
                with contextlib.suppress(ValueError):
                    self._marks.pop(int(key.rsplit("/", 1)[1], 16), None)
            self._cond.notify_all()

    # -- the backend ----------------------------------------------------------------------------------

    def _key(self, msg: AgentMessage) -> str:
        if isinstance(msg, ErrorBatch):
            return f"{self.prefix}/batch/{self.origin:016x}"
        kind = "error" if isinstance(msg, ErrorMessage) else "status"
        return f"{self.prefix}/{kind}/{msg.sender}"

    def _send(self, msg: AgentMessage, sample_time: float | None) -> None:
        if msg.sample_time != sample_time:  # the wire carries the stamp
            if isinstance(msg, ErrorMessage):
                msg = ErrorMessage(msg.sender, msg.tick, msg.error, sample_time)
            elif isinstance(msg, StatusMessage):
                msg = StatusMessage(msg.sender, msg.tick, msg.zeta, msg.health, sample_time)
            else:
                msg = ErrorBatch(msg.senders, msg.tick, msg.errors, sample_time)
        key = self._key(msg)
        pub = self._publishers.get(key)
        try:
            if pub is None:
                pub = self._publishers[key] = self._session.declare_publisher(key, **self._qos)
            with self._cond:
                self._sent += 1
                seq = self._sent
            pub.put(wrap(self.origin, seq, msg))
            if self.trace_tx is not None:
                self.trace_tx.append((math.nan if sample_time is None else sample_time, time.time()))
        except zenoh.ZError as exc:
            raise BusError(f"zenoh team bus: cannot publish on {key}: {exc}") from exc

    def _queue(self, origin: int, seq: int, msg: AgentMessage) -> None:  # holding _rx_lock
        self._inbox.append((origin, seq, msg))
        if origin == self.origin:
            self._echoed = seq
        elif self.trace_rx is not None:
            stamp = msg.sample_time
            self.trace_rx.append((math.nan if stamp is None else stamp, time.time()))

    def _received(self) -> None:  # holding _rx_lock
        self._cond.notify_all()

    def _receive(self) -> list[Stamped]:
        if self.lockstep_peers:
            return self._receive_lockstep()
        with self._cond:
            if not self._cond.wait_for(lambda: self._echoed >= self._sent, self.deliver_timeout_s):
                self.deliver_timeouts += 1
                log.warning("zenoh team bus: %d of this bus's messages not back after %.3g s; "
                            "delivering without them", self._sent - self._echoed, self.deliver_timeout_s)
            inbox, self._inbox = self._inbox, []
        inbox.sort(key=lambda e: (e[0], e[1]))
        return [(m, m.sample_time) for _, _, m in inbox]

    def _peer_origins(self) -> list[int]:  # holding _cond
        out = []
        for key in self._peers:
            with contextlib.suppress(ValueError):
                out.append(int(key.rsplit("/", 1)[1], 16))
        return out

    def _receive_lockstep(self) -> list[Stamped]:
        """deliver's half in lockstep (module docstring): mark, wait for the peers' marks of the same
        time and what they cover, take exactly that."""
        if self._clock is None:
            raise BusError("zenoh team bus: lockstep needs a clock (bind_clock)")
        now = float(self._clock())
        with self._cond:
            mine = self._sent
        key = f"{self._clock_prefix}{self.origin:016x}"
        pub = self._publishers.get(key)
        try:
            if pub is None:
                pub = self._publishers[key] = self._session.declare_publisher(key, **self._qos)
            pub.put(CLOCK_MARK.pack(CLOCK_MAGIC, 1, self.origin, now, mine))
        except zenoh.ZError as exc:
            raise BusError(f"zenoh team bus: cannot publish the clock mark on {key}: {exc}") from exc

        def ready() -> bool:
            if self._echoed < mine:
                return False
            for o in self._peer_origins():
                seq = self._marks.get(o, {}).get(now)
                if seq is None or self._seen.get(o, 0) < seq:
                    return False
            return True

        with self._cond:
            if not self._cond.wait_for(ready, self.deliver_timeout_s):
                self.deliver_timeouts += 1
                log.warning("zenoh team bus: lockstep at t=%.3f s: not every peer's tick arrived within "
                            "%.3g s; delivering what did", now, self.deliver_timeout_s)
            limit = {o: marks.get(now, 0) for o, marks in self._marks.items()}
            take: list[tuple[int, int, AgentMessage]] = []
            keep: list[tuple[int, int, AgentMessage]] = []
            for e in self._inbox:
                origin, seq = e[0], e[1]
                (take if origin == self.origin or seq <= limit.get(origin, seq) else keep).append(e)
            self._inbox = keep
            for marks in self._marks.values():
                for t in [t for t in marks if t <= now]:
                    del marks[t]
        position = self.position

        def first_row(m: AgentMessage) -> int:
            return position[m.senders[0] if isinstance(m, ErrorBatch) else m.sender]

        take.sort(key=lambda e: (first_row(e[2]), e[1]))
        return [(m, m.sample_time) for _, _, m in take]

    def _close(self) -> None:
        with contextlib.suppress(zenoh.ZError):  # goodbye first: a peer tells a close from a crash
            self._session.put(f"{self._bye_prefix}{self.origin:016x}", BYE.pack(BYE_MAGIC, 1, self.origin),
                              express=True, congestion_control=zenoh.CongestionControl.BLOCK)
        for undeclare in (self._token.undeclare, self._live_sub.undeclare, self._sub.undeclare,
                          *(p.undeclare for p in self._publishers.values())):
            with contextlib.suppress(zenoh.ZError):  # the session is going anyway
                undeclare()
        self._session.close()

    # -- waiting on other processes ---------------------------------------------------------------------

    def wait_peers(self, n: int, timeout_s: float) -> bool:
        """Wait until at least ``n`` other team buses under this prefix are alive; False on timeout."""
        with self._cond:
            return self._cond.wait_for(lambda: len(self._peers) >= n, timeout_s)

    def wait_queued(self, n: int, timeout_s: float) -> bool:
        """Wait until at least ``n`` received messages wait for the next deliver; False on timeout."""
        with self._cond:
            return self._cond.wait_for(lambda: len(self._inbox) >= n, timeout_s)

    def wait_received(self, n: int, timeout_s: float) -> bool:
        """Wait until at least ``n`` payloads were received in all (good or not); False on timeout."""
        with self._cond:
            return self._cond.wait_for(lambda: self.received >= n, timeout_s)

    def stats(self) -> dict[str, int]:
        return {**super().stats(), "deliver_timeouts": self.deliver_timeouts, "bad_marks": self.bad_marks,
                "peers_lost": self.peers_lost, "bad_byes": self.bad_byes}
