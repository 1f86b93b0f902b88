"""The message bus between agents: one interface (:class:`TeamBus`), several transports.

Semantics every backend keeps (tests/team_bus/ is the one contract suite, run on each):

* ``publish`` during tick k; ``deliver`` at the end of the tick makes everything published since
  the previous ``deliver`` visible at once, so every agent acts on the same information at tick
  k + 1 whatever order the agents run in;
* error messages go to the robots that subscribed to the sender (``subscribe_errors``), status
  messages to every subscriber, the sender included (so every agent's team clock sees the same ζ);
* ``errors(robot)`` is a mailbox: the newest ErrorMessage per sender; ``status(robot)`` the newest
  StatusMessage per sender (retained); ``status_events(robot)`` the status messages delivered by the
  latest ``deliver`` only;
* every message read back carries its sample time (host.team.messages): the sender's, or the bus
  clock's at ``publish`` when the sender gave none; :meth:`TeamBus.age` is how old it is now;
* per sender, messages are applied in publishing order (the newest wins);
* a received payload that is not one valid message, or repeats one already received, is counted
  (``bad_payload``, ``duplicates``) and dropped, never raised; a gap in an origin's sequence
  numbers is counted in ``lost``;
* after :meth:`TeamBus.close`, ``publish``, ``deliver`` and ``subscribe_errors`` raise
  :class:`host.errors.BusClosedError`; what was delivered stays readable.

``drop`` (optional) lets tests lose messages deterministically; it must be a function of
(message, receiver) alone (the order in which it is asked is not part of the contract).

Delays: ``delay`` (optional, like ``drop`` a function of (message, receiver) alone) gives the
seconds a message takes to reach a receiver.  With it, each (message, receiver) pair is held until
the bus clock reaches the message's sample time + its delay, and applied at the first ``deliver``
from then on, to that receiver alone; a pair older (by tick) than what the receiver already holds
from that sender is dropped and counted in ``reordered`` (the newest wins).  A delay of 0 gives
exactly the undelayed bus.  Receivers weigh what they read by its age (host.team.neighbours).

Silence: a bus with a clock and ``silence_after`` (s, default :data:`DEFAULT_SILENCE_S`; None or 0:
never) reports a sender it has delivered nothing from, to any receiver but itself, for that long:
once, as a StatusMessage with health 0 and ζ 0 (the sender's newest tick, the time it was last
heard) to every other receiver, appended to that deliver's status round and retained; counted in
``silenced``.  The agents' health logic then re-forms the team without it; the sender's next real
status replaces the verdict.

The shape follows python-can: :class:`TeamBus` holds the semantics as template methods
(``publish`` checks, stamps and counts, then calls the backend's ``_send``; ``deliver`` takes the
backend's ``_receive`` and applies it) and a backend only moves messages.  Backends are chosen by
name in host.team.bus_registry (kept apart from this base class): ``inproc``
(:class:`InProcessBus`, the default: in-process, embedded, no encoding at all) and ``zenoh``
(host.team.bus_zenoh.ZenohBus, eclipse-zenoh; optional).  The :class:`Bus` protocol is what the
agents need; anything implementing it works, TeamBus is the implementation shipped.

A bus takes an :class:`~host.team.messages.ErrorBatch` (the e_i of the agents batched in one
process, host.team.batch) and routes each of its messages like a single one (``drop`` is asked about
each); its error mailboxes are arrays indexed by (receiver, sender), which
:meth:`TeamBus.mailbox_arrays` hands to a batched reader: row r holds what was delivered to
receiver r, and only from the senders r subscribed to; :meth:`TeamBus.status_round` says which
status messages the latest ``deliver`` brought to which receivers.
"""

from __future__ import annotations

import abc
import heapq
import math
import struct
import threading
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, ClassVar, Protocol

import numpy as np

from host.ckernel import addr
from host.errors import BusClosedError, BusError, BusPayloadError
from host.team.messages import (
    AgentMessage,
    ErrorBatch,
    ErrorMessage,
    StatusMessage,
    decode_message,
    encode_message,
)
from host.team.neighbours import SilenceWatch

#: a message as a backend moves it: (message, its sample time or None)
Stamped = tuple[AgentMessage, "float | None"]

#: the envelope in front of every encoded message: magic, version, origin (u64), sequence (u64)
ENVELOPE = struct.Struct("<2sBQQ")
ENVELOPE_MAGIC = b"DB"
ENVELOPE_VERSION = 1

#: seconds without any message from a sender before the bus reports it silent (None/0: never)
DEFAULT_SILENCE_S = 3.0
#: a delayed message is due when the clock is within this of its due time (float sums of dt)
DUE_TOLERANCE_S = 1e-9


def wrap(origin: int, seq: int, msg: AgentMessage) -> bytes:
    """The bytes a transport carries for message number ``seq`` (1, 2, ...) of ``origin``."""
    return ENVELOPE.pack(ENVELOPE_MAGIC, ENVELOPE_VERSION, origin, seq) + encode_message(msg)


def unwrap(payload: bytes) -> tuple[int, int, AgentMessage]:
    """(origin, seq, message) of :func:`wrap`'s bytes; raises BusPayloadError on anything else."""
    if len(payload) < ENVELOPE.size:
        raise BusPayloadError(f"{len(payload)} bytes: shorter than the {ENVELOPE.size}-byte envelope")
    magic, version, origin, seq = ENVELOPE.unpack_from(payload)
    if magic != ENVELOPE_MAGIC:
        raise BusPayloadError(f"not a team-bus payload (starts with {bytes(payload[:2])!r})")
    if version != ENVELOPE_VERSION:
        raise BusPayloadError(f"envelope version {version}, this bus speaks {ENVELOPE_VERSION}")
    return origin, seq, decode_message(bytes(payload[ENVELOPE.size:]))


class Bus(Protocol):
    def subscribe_errors(self, robot: int, senders: Iterable[int]) -> None: ...

    def publish(self, msg: AgentMessage) -> None: ...

    def deliver(self) -> None: ...

    def errors(self, robot: int) -> Mapping[int, ErrorMessage]: ...

    def status(self, robot: int) -> Mapping[int, StatusMessage]: ...

    def status_events(self, robot: int) -> Sequence[StatusMessage]: ...


class TeamBus(abc.ABC):
    """The bus semantics (module docstring) over a backend's ``_send``/``_receive``/``_close``.

    ``subscribers``: every robot id this bus knows (the whole team; a message from or to another
    id is refused).  ``clock``: returns now (s, controller time); it stamps messages published
    without a sample time and gives :meth:`age`.  :meth:`bind_clock` sets it later."""

    backend: ClassVar[str] = ""

    def __init__(self, subscribers: Iterable[int], *, clock: Callable[[], float] | None = None,
                 silence_after: float | None = DEFAULT_SILENCE_S) -> None:
        ids = list(subscribers)
        if len(set(ids)) != len(ids):
            raise BusError(f"bus subscribers must be distinct, got {ids}")
        self.ids = ids
        self.position = {r: k for k, r in enumerate(ids)}  # robot id -> its row in the mailbox arrays
        n = len(ids)
        self._routes = np.zeros((n, n), dtype=bool)  # [sender, receiver]: receiver subscribed to sender
        self._routes_version = 0  # bumped by every subscription (_deliver_errors caches the routing)
        self._deliver_kernel: Any = None  # _c_deliver's compiled call (None: not looked up, False: none)
        # sender rows -> (version, src, dst, cols, dst * R + cols): _deliver_errors' routing
        self._route_cache: dict[tuple[int, ...], tuple[Any, ...]] = {}
        self._err_value = np.zeros((n, n, 2))  # [receiver, sender]: the newest e_sender delivered
        self._err_tick = np.zeros((n, n), dtype=np.int64)  # ... its tick
        self._err_has = np.zeros((n, n), dtype=bool)  # ... whether one was delivered at all
        self._err_time = np.full((n, n), np.nan)  # ... its sample time (NaN: none)
        self._status = np.full((n, n), None, dtype=object)  # [receiver, sender]: the newest StatusMessage
        self._status_time = np.full((n, n), np.nan)  # [receiver, sender]: its sample time (NaN: none)
        self._round: list[StatusMessage] = []  # the status messages of the latest deliver, in order
        self._round_got: np.ndarray | None = None  # (M, n) which receivers got each of them (None: all)
        self.published = 0  # single messages published here (a batch counts its senders)
        self.dropped = 0  # (message, receiver) pairs ``drop`` lost
        self.bad_payload = 0  # received payloads that were not one valid message
        self.duplicates = 0  # received payloads not newer than their origin's newest (repeated)
        self.lost = 0  # gaps in an origin's sequence numbers
        self.received = 0  # payloads given to receive_raw (good or not)
        self.drop: Callable[[AgentMessage, int], bool] | None = None  # True: lose msg for receiver
        #: seconds msg takes to reach receiver (None: none; see "Delays" in the module docstring)
        self.delay: Callable[[AgentMessage, int], float] | None = None
        self.deliveries = 0  # deliver calls so far (readers cache per delivery)
        self.reordered = 0  # delayed (message, receiver) pairs older than what the receiver held
        self.silenced = 0  # silence verdicts given (host.team.neighbours.SilenceWatch)
        self.silenced_senders: list[tuple[int, float]] = []  # (robot, bus time) of each verdict
        self._held: list[tuple[float, int, int, AgentMessage]] = []  # (due, order, receiver row, msg)
        self._held_order = 0
        self._watch = None if not silence_after else SilenceWatch(n, silence_after)
        self._clock = clock
        self._closed = False
        self._seen: dict[int, int] = {}  # origin -> its newest sequence number received
        self._rx_lock = threading.Lock()  # receive_raw may run on a transport's thread

    # -- set-up ---------------------------------------------------------------------------------------

    @classmethod
    def from_config(cls, cfg: Any, subscribers: Iterable[int], *,
                    clock: Callable[[], float] | None = None, **options: Any) -> TeamBus:
        """A bus from the lab config's ``team_bus`` section (host.team.bus_registry.TeamBusConfig);
        a backend reads the settings it has, the in-process one none."""
        options.setdefault("silence_after", getattr(cfg, "silence_after_s", DEFAULT_SILENCE_S) or None)
        return cls(subscribers, clock=clock, **options)

    def bind_clock(self, clock: Callable[[], float]) -> None:
        """Use ``clock`` (now, s, controller time) for stamping and :meth:`age` from now on."""
        self._clock = clock

    @property
    def has_clock(self) -> bool:
        return self._clock is not None

    def now(self) -> float | None:
        """The clock's now (s, what :meth:`publish` stamps a message without a sample time with), or
        None without a clock."""
        return None if self._clock is None else float(self._clock())

    @property
    def closed(self) -> bool:
        return self._closed

    def _require_open(self) -> None:
        if self._closed:
            raise BusClosedError(f"the {self.backend or type(self).__name__} team bus is closed")

    def _check(self, robot: int) -> int:
        k = self.position.get(robot)
        if k is None:
            raise BusError(f"robot {robot} is not a subscriber of this bus")
        return k

    def subscribe_errors(self, robot: int, senders: Iterable[int]) -> None:
        self._require_open()
        k = self._check(robot)
        for s in senders:
            self._routes[self._check(s), k] = True
        self._routes_version += 1

    # -- template methods -----------------------------------------------------------------------------

    def publish(self, msg: AgentMessage) -> None:
        """Check ``msg``, stamp it (its sample time, else the clock's now), count it, send it."""
        if self._closed:
            self._require_open()
        if isinstance(msg, ErrorBatch):
            if not all(map(self.position.__contains__, msg.senders)):  # (one C-level pass when all are)
                for s in msg.senders:
                    self._check(s)  # names the first stranger
            self.published += len(msg.senders)
        elif isinstance(msg, (ErrorMessage, StatusMessage)):
            self._check(msg.sender)
            self.published += 1
        else:
            raise BusError(f"not a team message: {msg!r}")
        t = msg.sample_time
        if t is None and self._clock is not None:
            t = float(self._clock())
        self._send(msg, t)

    def deliver(self) -> None:
        """Make everything published since the previous deliver visible (module docstring)."""
        self._require_open()
        self.deliveries += 1
        pending = self._receive()
        if self.delay is None and not self._held:
            self._apply(pending)
        else:
            self._apply_delayed(pending)
        if self._watch is not None and self._clock is not None:
            self._silence(float(self._clock()))

    def close(self) -> None:
        """Release the transport; idempotent.  Later publish/deliver/subscribe raise BusClosedError."""
        if not self._closed:
            self._closed = True
            self._close()

    def __enter__(self) -> TeamBus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def receive_raw(self, payload: bytes) -> bool:
        """Take one payload a transport received (:func:`wrap`'s bytes): decode it, drop it if it is
        bad (``bad_payload``) or not newer than its origin's newest (``duplicates``), count a gap in
        ``lost``, else queue it for the next ``deliver``.  True when it was queued.  Never raises
        for the payload's content; thread-safe."""
        try:
            origin, seq, msg = unwrap(payload)
            known = self._known(msg)
        except BusPayloadError:
            known = False
        with self._rx_lock:
            self.received += 1
            try:
                if not known:
                    self.bad_payload += 1
                    return False
                last = self._seen.get(origin, 0)
                if seq <= last:
                    self.duplicates += 1
                    return False
                self.lost += seq - last - 1
                self._seen[origin] = seq
                self._queue(origin, seq, msg)
                return True
            finally:
                self._received()

    def _received(self) -> None:  # noqa: B027 - a hook, empty by default
        """Called holding the receive lock after each payload :meth:`receive_raw` took (a backend
        that waits on received payloads wakes its waiters here)."""

    def _known(self, msg: AgentMessage) -> bool:
        senders = msg.senders if isinstance(msg, ErrorBatch) else (msg.sender,)
        return all(s in self.position for s in senders)

    # -- what a backend provides ----------------------------------------------------------------------

    @abc.abstractmethod
    def _send(self, msg: AgentMessage, sample_time: float | None) -> None:
        """Transmit one checked message with its sample time."""

    @abc.abstractmethod
    def _receive(self) -> list[Stamped]:
        """Everything to apply at this deliver, in order (per sender: publishing order)."""

    @abc.abstractmethod
    def _queue(self, origin: int, seq: int, msg: AgentMessage) -> None:
        """Queue a message :meth:`receive_raw` accepted (called holding the receive lock)."""

    def _close(self) -> None:  # noqa: B027 - a hook, empty by default
        """Release the transport (called once)."""

    # -- applying a delivery (shared by every backend) -------------------------------------------------

    def _deliver_errors(self, senders: list[int], tick: int | np.ndarray, values: np.ndarray,
                        t: float | np.ndarray | None, make: Callable[[int], ErrorMessage]) -> None:
        """Route the errors values[i] (N, 2) of senders (rows in the mailbox arrays) published at tick
        with sample time t (each one for all, or (N,) one each; t NaN/None: none); make(i) builds
        message i for ``drop``."""
        # the pairs (index into senders, receiver row) and the senders' columns: the same every tick
        # for the same senders until a subscription changes (cached; _routes_version)
        key = tuple(senders)
        got = self._route_cache.get(key)
        if got is None or got[0] != self._routes_version:
            if len(self._route_cache) > 64:  # many different sender sets (single messages): start over
                self._route_cache.clear()
            src, dst = np.nonzero(self._routes[senders])
            src = np.ascontiguousarray(src, dtype=np.int64)  # nonzero's answers may be strided views
            cols = np.asarray(senders)[src]
            got = self._route_cache[key] = (self._routes_version, src, dst, cols, dst * len(self.ids) + cols)
        _, src, dst, cols, flat = got
        if self.drop is not None and len(src):
            ids, drop = self.ids, self.drop
            keep = [not drop(make(i), ids[r]) for i, r in zip(src.tolist(), dst.tolist(), strict=True)]
            self.dropped += keep.count(False)
            src, flat = src[keep], flat[keep]
        elif (len(src) and not isinstance(tick, np.ndarray) and not isinstance(t, np.ndarray)
              and self._deliver_kernel is not False and self._c_deliver(got, values, tick, t)):
            return  # the writes below, done in one compiled call
        # written through flat views of the (R, R) mailboxes at dst * R + cols: the cells [dst, cols]
        n2 = len(self.ids) ** 2
        self._err_value.reshape(n2, 2)[flat] = values[src]
        self._err_tick.reshape(n2)[flat] = tick[src] if isinstance(tick, np.ndarray) and tick.ndim else tick
        self._err_has.reshape(n2)[flat] = True
        if isinstance(t, np.ndarray) and t.ndim:
            self._err_time.reshape(n2)[flat] = t[src]
        else:
            self._err_time.reshape(n2)[flat] = math.nan if t is None else t

    def _c_deliver(self, route: tuple[Any, ...], values: np.ndarray, tick: int, t: float | None) -> bool:
        """_deliver_errors' writes for an undropped batch with one tick and sample time, compiled
        (host.team.batch_kernel daftc_deliver_errors: the same cells, the same values); False when
        the kernel is not there (no compiler, ``DAFTC_AGENTS=numpy``), the values are not float64
        C-contiguous (N, 2), or the tick does not fit: the numpy writes run."""
        if self._deliver_kernel is None:
            from host.team import batch_kernel  # here: batch_kernel imports the control package

            lib = batch_kernel.load()
            self._deliver_kernel = False if lib is None else lib.daftc_deliver_errors
            self._deliver_tab = np.zeros(7, dtype=np.uintp)
            self._deliver_keep: list[Any] = [None] * 7
        if self._deliver_kernel is False or not (isinstance(tick, int) and -2**62 < tick < 2**62):
            return False
        if values.dtype != np.float64 or not values.flags.c_contiguous or values.ndim != 2 \
                or values.shape[1] != 2:
            return False
        _, src, _, _, flat = route
        arrays = (src, flat, values, self._err_value, self._err_tick, self._err_has, self._err_time)
        if not (src.flags.c_contiguous and flat.flags.c_contiguous and flat.dtype == np.int64):
            return False
        keep, tab = self._deliver_keep, self._deliver_tab
        for i, a in enumerate(arrays):
            if a is not keep[i]:
                keep[i] = a
                tab[i] = addr(a)
        self._deliver_kernel(addr(tab), len(src), tick, math.nan if t is None else float(t))
        return True

    def _apply(self, pending: list[Stamped]) -> None:
        drop = self.drop
        statuses: list[StatusMessage] = []
        singles = [(m, t) for m, t in pending if isinstance(m, ErrorMessage)]
        rows = [self.position[m.sender] for m, _ in singles]
        # the single e_i of a round at once (the per-agent agents publish one each per tick): the same
        # writes as one by one when they are all there is to route and no sender repeats (then no
        # write can overwrite another, and drop is asked the same questions in the same order)
        together = (len(singles) > 1 and len(set(rows)) == len(rows)
                    and not any(isinstance(m, ErrorBatch) for m, _ in pending))
        if together:
            def make(i: int) -> ErrorMessage:
                m, t = singles[i]
                return m if m.sample_time == t else ErrorMessage(m.sender, m.tick, m.error, t)

            self._deliver_errors(rows, np.array([m.tick for m, _ in singles], dtype=np.int64),
                                 np.array([m.error for m, _ in singles], dtype=float).reshape(len(rows), 2),
                                 np.array([math.nan if t is None else t for _, t in singles]), make)
        for msg, t in pending:
            if isinstance(msg, ErrorBatch):
                if drop is not None:
                    msgs = msg.messages() if msg.sample_time == t else \
                        ErrorBatch(msg.senders, msg.tick, msg.errors, t).messages()
                else:
                    msgs = []
                self._deliver_errors([self.position[s] for s in msg.senders], msg.tick, msg.errors, t,
                                     msgs.__getitem__)
            elif isinstance(msg, ErrorMessage):
                if together:
                    continue
                value = np.array([msg.error], dtype=float)
                self._deliver_errors([self.position[msg.sender]], msg.tick, value, t,
                                     lambda _i, m=msg, t=t: m if m.sample_time == t else
                                     ErrorMessage(m.sender, m.tick, m.error, t))
            else:
                if msg.sample_time != t:
                    msg = StatusMessage(msg.sender, msg.tick, msg.zeta, msg.health, t)
                statuses.append(msg)
        got = None
        if drop is not None and statuses:  # a broadcast: every receiver, the sender included
            got = np.array([[not drop(m, r) for r in self.ids] for m in statuses], dtype=bool)
            self.dropped += int(got.size - got.sum())
        for i, m in enumerate(statuses):  # in publishing order: the newest per sender is kept
            col = self.position[m.sender]
            t = math.nan if m.sample_time is None else m.sample_time
            if got is None:
                self._status[:, col] = m
                self._status_time[:, col] = t
            else:
                self._status[got[i], col] = m
                self._status_time[got[i], col] = t
        self._round, self._round_got = statuses, got

    def _apply_delayed(self, pending: list[Stamped]) -> None:
        """The delivery with ``delay`` (module docstring, Delays): each (message, receiver) pair is
        held until the bus clock reaches its sample time + delay, then applied to that receiver
        alone; a pair older (by tick) than what the receiver holds from that sender is dropped
        (``reordered``)."""
        now = float(self._clock()) if self._clock is not None else math.inf
        drop, delay, ids, held = self.drop, self.delay, self.ids, self._held
        for msg, t in pending:
            if isinstance(msg, ErrorBatch):
                msgs: list[AgentMessage] = list(ErrorBatch(msg.senders, msg.tick, msg.errors, t).messages())
            elif isinstance(msg, ErrorMessage):
                msgs = [msg if msg.sample_time == t else ErrorMessage(msg.sender, msg.tick, msg.error, t)]
            else:
                msgs = [msg if msg.sample_time == t else StatusMessage(msg.sender, msg.tick, msg.zeta,
                                                                       msg.health, t)]
            for m in msgs:
                col = self.position[m.sender]
                rows = (np.nonzero(self._routes[col])[0].tolist() if isinstance(m, ErrorMessage)
                        else range(len(ids)))
                for r in rows:
                    if drop is not None and drop(m, ids[r]):
                        self.dropped += 1
                        continue
                    d = 0.0 if delay is None else float(delay(m, ids[r]))
                    if not (d >= 0.0 and math.isfinite(d)):
                        raise BusError(f"team bus delay must be a finite number of seconds >= 0, got {d!r}")
                    due = (now if m.sample_time is None else m.sample_time) + d
                    self._held_order += 1
                    heapq.heappush(held, (due, self._held_order, r, m))
        statuses: list[StatusMessage] = []
        index: dict[int, int] = {}
        receivers: list[list[int]] = []
        while held and held[0][0] <= now + DUE_TOLERANCE_S:
            _, _, r, m = heapq.heappop(held)
            col = self.position[m.sender]
            if isinstance(m, ErrorMessage):
                if self._err_has[r, col] and m.tick < self._err_tick[r, col]:
                    self.reordered += 1
                    continue
                self._err_value[r, col] = m.error
                self._err_tick[r, col] = m.tick
                self._err_has[r, col] = True
                self._err_time[r, col] = math.nan if m.sample_time is None else m.sample_time
            elif isinstance(m, StatusMessage):
                old = self._status[r, col]
                if old is not None and m.tick < old.tick:
                    self.reordered += 1
                    continue
                self._status[r, col] = m
                self._status_time[r, col] = math.nan if m.sample_time is None else m.sample_time
                i = index.setdefault(id(m), len(statuses))
                if i == len(statuses):
                    statuses.append(m)
                    receivers.append([])
                receivers[i].append(r)
        got = np.zeros((len(statuses), len(ids)), dtype=bool)
        for i, rows in enumerate(receivers):
            got[i, rows] = True
        self._round, self._round_got = statuses, got

    def _silence(self, now: float) -> None:
        """Give every other receiver a health answer 0 (a StatusMessage with health 0, ζ 0, the
        sender's newest tick and the time it was last heard) for each sender this process has
        heard nothing from for ``silence_after`` s (host.team.neighbours.SilenceWatch), appended to
        the latest deliver's status round."""
        heard = np.fmax(self._err_time, self._status_time)
        heard.ravel()[::heard.shape[0] + 1] = np.nan  # the diagonal: a sender hearing itself says
        # nothing of its link (np.fill_diagonal's writes, without its checks)
        assert self._watch is not None
        silent = self._watch.update(np.fmax.reduce(heard, axis=0), now)
        if not silent:
            return
        n = len(self.ids)
        round_, got = list(self._round), self._round_got
        got = np.ones((len(round_), n), dtype=bool) if got is None else got
        rows = [got]
        for col in silent:
            last = self._watch.last[col]
            others = np.arange(n) != col
            ticks = [m.tick for m in self._status[others, col].tolist() if m is not None]
            ticks += self._err_tick[others & self._err_has[:, col], col].tolist()
            verdict = StatusMessage(self.ids[col], max(ticks, default=0), 0.0, 0,
                                    None if math.isnan(last) else float(last))
            to = np.ones(n, dtype=bool)
            to[col] = False
            self._status[to, col] = verdict  # _status_time keeps the last real one: not "heard"
            round_.append(verdict)
            rows.append(to[None, :])
            self.silenced += 1
            self.silenced_senders.append((self.ids[col], now))
        self._round, self._round_got = round_, np.concatenate(rows, axis=0)

    # -- reading --------------------------------------------------------------------------------------

    def errors(self, robot: int) -> Mapping[int, ErrorMessage]:
        k = self._check(robot)
        has = self._err_has[k]
        ids = self.ids
        ticks, values = self._err_tick[k].tolist(), self._err_value[k].tolist()
        times = self._err_time[k].tolist()
        return {ids[j]: ErrorMessage(ids[j], ticks[j], (values[j][0], values[j][1]),
                                     None if math.isnan(times[j]) else times[j])
                for j in np.nonzero(has)[0].tolist()}

    def mailbox_row(self, robot: int) -> tuple[list[list[float]], list[int], list[bool]]:
        """Robot's error mailbox as lists indexed by sender row (``position``): the newest e delivered
        ([e_R, e_L] each), its tick and whether one was delivered; what :meth:`errors` holds, without
        building the messages."""
        k = self._check(robot)
        return self._err_value[k].tolist(), self._err_tick[k].tolist(), self._err_has[k].tolist()

    def mailbox_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The error mailboxes, indexed [receiver row, sender row] (rows: ``position``): the newest
        e delivered (n, n, 2), its tick (n, n) and whether one was delivered (n, n).  Read-only."""
        return self._err_value, self._err_tick, self._err_has

    def mailbox_times(self) -> np.ndarray:
        """The sample time of each mailbox entry, (n, n) [receiver row, sender row], s (NaN: none
        delivered, or delivered without one).  Read-only."""
        return self._err_time

    def status(self, robot: int) -> Mapping[int, StatusMessage]:
        k = self._check(robot)
        return {r: m for r, m in zip(self.ids, self._status[k].tolist(), strict=True) if m is not None}

    def status_events(self, robot: int) -> Sequence[StatusMessage]:
        k = self._check(robot)
        if self._round_got is None:
            return list(self._round)
        return [m for m, got in zip(self._round, self._round_got[:, k].tolist(), strict=True) if got]

    def status_round(self) -> tuple[list[StatusMessage], np.ndarray | None]:
        """The status messages the latest ``deliver`` delivered, in order, and which receivers got
        each, (M, n) by receiver row (None: every receiver got every one).  Read-only."""
        return self._round, self._round_got

    def age(self, msg: AgentMessage, now: float | None = None) -> float | None:
        """How old ``msg`` is at ``now`` (default: the clock's now), s; None without a sample time
        or a clock."""
        if msg.sample_time is None:
            return None
        if now is None:
            if self._clock is None:
                return None
            now = float(self._clock())
        return now - msg.sample_time

    def stats(self) -> dict[str, int]:
        """The counters: published, dropped, received, bad_payload, duplicates, lost."""
        return {"published": self.published, "dropped": self.dropped, "received": self.received,
                "bad_payload": self.bad_payload, "duplicates": self.duplicates, "lost": self.lost,
                "reordered": self.reordered, "silenced": self.silenced}


class InProcessBus(TeamBus):
    """The in-process backend (``inproc``, the default): messages are handed over as objects, never
    encoded; deterministic.  Payloads given to :meth:`TeamBus.receive_raw` (a bridge from another
    transport) are applied after the messages published here, in the order they came."""

    backend = "inproc"

    def __init__(self, subscribers: Iterable[int], *, clock: Callable[[], float] | None = None,
                 silence_after: float | None = DEFAULT_SILENCE_S) -> None:
        super().__init__(subscribers, clock=clock, silence_after=silence_after)
        self._pending: list[Stamped] = []
        self._raw: list[Stamped] = []

    def _send(self, msg: AgentMessage, sample_time: float | None) -> None:
        self._pending.append((msg, sample_time))

    def _queue(self, origin: int, seq: int, msg: AgentMessage) -> None:
        self._raw.append((msg, msg.sample_time))

    def _receive(self) -> list[Stamped]:
        pending, self._pending = self._pending, []
        if self._raw:
            with self._rx_lock:
                raw, self._raw = self._raw, []
            pending.extend(raw)
        return pending
