"""The tick's per-row fast paths against their plain references, bit for bit.

TeamController's glue "fast" runs some per-row steps as Python floats for small teams
(``_battery_rows`` for :meth:`TeamController._battery`, ``_eta_out_rows`` for
:meth:`TeamController._eta_out`): the same IEEE operations in the same order, so the same values.
tests/controller/test_tick_glue.py compares whole ticks, where no wheel is isolated (θ̂ scale 1,
loss 0); here the inputs are drawn so that every term counts: random losses, both wheel-speed
modes, rows whose newest wheel sample is outside the window or missing, and hostile voltages.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from host.team.config import TeamControllerConfig
from host.team.controller import ROWS_IN_PYTHON, TeamController

DT = 0.01


def _controller(n: int) -> TeamController:
    ctl = TeamController(list(range(1, n + 1)), TeamControllerConfig())
    rng = np.random.default_rng(n)
    for k in range(6):  # a few intervals in the window, with real twin speeds
        ctl.inputs.push(rng.uniform(-1.0, 1.0, (n, 2)), DT, None, k + 1, (k + 1) * DT)
    return ctl


@pytest.mark.parametrize("average", [True, False])
@pytest.mark.parametrize("n", [1, 4, 7, ROWS_IN_PYTHON])
def test_eta_out_rows_equals_the_reference(n: int, average: bool) -> None:
    ctl = _controller(n)
    rng = np.random.default_rng(100 + n)
    ticks = [iv.tick for iv in ctl.inputs.fusion_window()]
    for trial in range(40):
        choices = [*ticks, ticks[0] - 1, -3]  # in the window, just before it, never sampled
        ctl._newest_wheels = [None if rng.random() < 0.2 else
                              (int(rng.choice(choices)), float(rng.normal(0, 5)), float(rng.normal(0, 5)))
                              for _ in range(n)]
        if trial == 0:
            ctl._newest_wheels = [None] * n
        model_now = rng.normal(0.0, 8.0, (n, 2))
        loss = np.where(rng.random((n, 2)) < 0.5, rng.uniform(-1.0, 0.0, (n, 2)), 0.0)
        a = ctl._eta_out(model_now, loss, average)
        b = ctl._eta_out_rows(model_now, loss, average)
        assert a.shape == b.shape == (n, 2)
        assert np.array_equal(a, b), f"trial {trial}"
        assert b is not model_now


def test_eta_out_rows_catches_a_changed_term() -> None:
    """The comparison above can fail: a row whose loss is not 0 differs if the drive term is dropped."""
    ctl = _controller(3)
    tick = ctl.inputs.fusion_window()[0].tick
    ctl._newest_wheels = [(tick, 1.0, 2.0)] * 3
    model_now, loss = np.ones((3, 2)), np.full((3, 2), -0.5)
    a = ctl._eta_out(model_now, loss, True)
    b = ctl._eta_out(model_now, np.zeros((3, 2)), True)
    assert not np.array_equal(a, b)
    assert np.array_equal(ctl._eta_out_rows(model_now, loss, True), a)


class _M:
    def __init__(self, v: object) -> None:
        self.battery_voltage = v


@pytest.mark.parametrize("n", [1, 4, 9])
def test_battery_rows_equals_the_reference_on_hostile_voltages(n: int) -> None:
    a, b = _controller(n), _controller(n)
    rng = np.random.default_rng(7 + n)
    pool: list[object] = [None, -1.0, 0.0, math.nan, math.inf, 7, 6.9, 7.4, 8.1, np.float64(7.2)]
    for tick in range(200):
        arrived: list[tuple[_M, ...]] = []
        for _ in range(n):
            u = rng.random()
            if u < 0.2:
                arrived.append(())
            else:
                count = 1 + int(rng.random() < 0.2)
                arrived.append(tuple(_M(pool[int(rng.integers(len(pool)))] if rng.random() < 0.4
                                        else float(rng.uniform(6.0, 8.4))) for _ in range(count)))
        alpha = float(rng.choice([0.01, 0.2, 1.0]))
        with np.errstate(invalid="ignore"):  # inf - inf in the reference's low-pass
            a._battery(arrived, alpha)  # type: ignore[arg-type]
        b._battery_rows(arrived, alpha)  # type: ignore[arg-type]
        assert np.array_equal(a.supply, b.supply, equal_nan=True), f"tick {tick}"
        assert np.array_equal(a._supply_seen, b._supply_seen), f"tick {tick}"
    assert b._supply_seen.all()


def _time_aged(now: float, age: float) -> float:
    """A sample time t with now - t == age exactly (searched among the floats next to now - age)."""
    t = now - age
    for _ in range(64):
        if now - t == age:
            return t
        t = float(np.nextafter(t, -np.inf if now - t < age else np.inf))
    raise AssertionError(f"no float t with {now} - t == {age}")


def test_compiled_mailbox_weights_equal_neighbour_weights_bit_for_bit() -> None:
    """TeamLaw.stage_mailbox_weights (C) against host.team.neighbours.NeighbourWeights.matrix on
    random mailboxes: nothing delivered, unstamped entries (the tick rule) on both sides of the
    oldest tick, ages at, below and above full and max_age; and the arrays rebound when replaced."""
    from host.team import batch_kernel
    from host.team.bus import InProcessBus
    from host.team.neighbours import NeighbourWeights

    lib = batch_kernel.load()
    if lib is None:
        pytest.skip("no C compiler: the numpy weights run (tested elsewhere)")
    cfg = TeamControllerConfig()
    # dyadic ages (1/64 s, 1/8 s) so that now - t can equal them exactly: the boundaries are reached
    rules = replace(cfg.team, neighbour_age_full=1 / 64, neighbour_age_max=1 / 8)
    n = 9
    bus = InProcessBus(list(range(1, n + 1)))
    law = batch_kernel.TeamLaw(lib, cfg, n)
    ref = NeighbourWeights(bus, rules)
    rng = np.random.default_rng(5)
    full, max_age = rules.neighbour_age_full, rules.neighbour_age_max
    checked = ties = 0
    for trial in range(60):
        tick_no, now = 50 + trial, 0.5 + trial / 64
        bus._err_has[...] = rng.random((n, n)) < 0.8
        bus._err_tick[...] = tick_no - rng.integers(0, rules.message_max_age + 4, (n, n))
        ages = rng.choice([0.0, full, max_age, 0.5 * (full + max_age), max_age * 2, full * 0.5], (n, n))
        ages += np.where(rng.random((n, n)) < 0.5, rng.normal(0.0, 0.01, (n, n)), 0.0)
        times = np.where(rng.random((n, n)) < 0.2, np.nan, now - ages)
        for i, j in zip(*np.nonzero(rng.random((n, n)) < 0.15), strict=True):  # exact ties at full, max_age
            times[i, j] = _time_aged(now, full if rng.random() < 0.5 else max_age)
        bus._err_time[...] = times
        bus.deliveries += 1  # the reference caches per delivery
        if trial == 30:  # a bus that replaced its arrays: the kernel must read the new ones
            bus._err_time = bus._err_time.copy()
            bus._err_has = bus._err_has.copy()
        want = ref.matrix(tick_no, now)
        got = law.stage_mailbox_weights(bus.mailbox_times(), bus._err_tick, bus._err_has, now,
                                        tick_no - 1 - ref.max_ticks, ref.full, ref.max_age)
        assert np.array_equal(want, got), f"trial {trial}"
        checked += int(((want > 0) & (want < 1)).sum())
        ties += int(((now - times == full) | (now - times == max_age)).sum())
    assert checked > 0 and ties > 0  # the linear part and the exact boundaries were reached
    with pytest.raises(ValueError):
        law.stage_mailbox_weights(bus._err_time.astype(np.float32), bus._err_tick, bus._err_has, 0.0, 0,
                                  full, max_age)


def test_addr_is_the_array_interface_address_for_every_kind_of_array() -> None:
    """host.ckernel.addr (buffer protocol, with the array-interface fallback) against numpy's own
    data address: plain, views with an offset, strided, read-only, empty, bool and int arrays."""
    from host.ckernel import addr

    base = np.arange(60.0).reshape(5, 12)
    ro = np.arange(6.0)
    ro.flags.writeable = False
    cases = [base, base[2:], base[1, 3:], base[:, 1], base[::2, ::3], ro, ro[2:], np.zeros(0),
             np.zeros((3, 0)), np.ones(5, dtype=bool), np.arange(7, dtype=np.int64)[3:],
             np.broadcast_to(base[0], (4, 12))]
    for a in cases:
        assert addr(a) == a.__array_interface__["data"][0], (a.shape, a.strides, a.flags.writeable)


class _NoCache(dict):  # type: ignore[type-arg]
    """A route cache that never keeps anything: the bus routes from _routes every time (the reference)."""

    def __setitem__(self, key: object, value: object) -> None:
        pass


def test_the_bus_route_cache_follows_subscriptions_made_between_deliveries() -> None:
    """host.team.bus caches each sender set's routing; subscriptions made later (the team re-forms,
    an agent joins) must route exactly as without the cache, batches and single messages alike."""
    from host.team.bus import InProcessBus
    from host.team.messages import ErrorBatch, ErrorMessage

    ids = list(range(1, 7))
    cached, plain = InProcessBus(ids), InProcessBus(ids)
    plain._route_cache = _NoCache()
    rng = np.random.default_rng(11)
    for tick in range(1, 80):
        if rng.random() < 0.25:  # a new subscription
            robot = int(rng.choice(ids))
            senders = [int(s) for s in rng.choice(ids, size=int(rng.integers(1, 4)), replace=False)]
            for bus in (cached, plain):
                bus.subscribe_errors(robot, senders)
        group = [int(s) for s in rng.choice(ids, size=int(rng.integers(1, 5)), replace=False)]
        errors = rng.normal(0.0, 1.0, (len(group), 2))
        for bus in (cached, plain):
            if tick % 3:
                bus.publish(ErrorBatch(tuple(group), tick, errors.copy()))
            else:
                for s, e in zip(group, errors.tolist(), strict=True):
                    bus.publish(ErrorMessage(s, tick, (e[0], e[1])))
            bus.deliver()
        for a, b in zip(cached.mailbox_arrays(), plain.mailbox_arrays(), strict=True):
            assert np.array_equal(a, b), f"tick {tick}"
    assert cached._route_cache and cached._err_has.sum() > 6


def _silence_oracle(last: np.ndarray, silent: np.ndarray, start: float, heard: np.ndarray, now: float,
                    after: float) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """SilenceWatch.update as first written (every array operation on every call): the oracle."""
    newer = heard > last
    newer |= np.isnan(last) & ~np.isnan(heard)
    silent = silent & ~newer
    last = np.fmax(last, heard)
    since = np.where(np.isnan(last), start, last)
    new = ~silent & (now - since > after)
    silent = silent | new
    return last, silent, np.nonzero(new)[0].tolist()


def test_silence_watch_shortcuts_give_the_oracle_verdicts() -> None:
    """host.team.neighbours.SilenceWatch.update skips the un-silencing test while nobody is silent
    and the never-heard test once everyone was heard; on random hearing patterns (senders never
    heard, going quiet, coming back, NaN rounds) it must give the oracle's verdicts and state."""
    from host.team.neighbours import SilenceWatch

    rng = np.random.default_rng(3)
    n, after = 6, 0.05
    watch = SilenceWatch(n, after)
    last, silent = np.full(n, np.nan), np.zeros(n, dtype=bool)
    quiet = np.zeros(n, dtype=bool)
    verdicts = 0
    for k in range(400):
        now = 0.01 * (k + 1)
        if rng.random() < 0.05:
            quiet ^= rng.random(n) < 0.3  # some senders go quiet, some come back
        heard = np.where(quiet | (k < 3 + np.arange(n)), np.nan, now - 0.01 * rng.integers(0, 3, n))
        want = _silence_oracle(last, silent, 0.01, heard, now, after)
        got = watch.update(heard, now)
        last, silent = want[0], want[1]
        assert got == want[2], f"tick {k}"
        assert np.array_equal(watch.last, last, equal_nan=True) and np.array_equal(watch.silent, silent)
        verdicts += len(got)
    assert verdicts >= 3 and watch._all_heard


def test_take_flags_are_the_rows_with_a_finite_value() -> None:
    """SampleBuffer.take_flags: the flags the plain glue computes as np.isfinite(y).any(axis=1), on
    random groups with NaN / inf values (dropped), out-of-window slots and unbounded samples."""
    from host.estimation.fusion import SampleBuffer

    rng = np.random.default_rng(9)
    n = 5
    a, b = SampleBuffer(n, 0.01), SampleBuffer(n, 0.01)
    groups = {"pose": 3, "wheels": 2, "gyro": 1}
    for slot in range(1, 120):
        for _ in range(int(rng.integers(0, 8))):
            row, group = int(rng.integers(n)), str(rng.choice(list(groups)))
            size = groups[group]
            bad = rng.choice([np.nan, np.inf])
            vals = tuple(float(v) for v in np.where(rng.random(size) < 0.2, bad, rng.normal(size=size)))
            target = int(rng.choice([slot, slot + 1, -1, -2]))
            unc = float(rng.choice([0.0, 0.005, 1.0]))
            stamp = 0.01 * slot + 0.001 * float(rng.random())
            for buf in (a, b):
                buf.add(row, group, vals, stamp, target, 0.01 * slot, unc)
        y = a.take(slot)
        y2, flags = b.take_flags(slot)
        assert np.array_equal(y, y2, equal_nan=True)
        assert flags == np.isfinite(y).any(axis=1).tolist(), f"slot {slot}"


def test_safety_board_whole_array_delivery_equals_the_masked_writes() -> None:
    """host.control.safety_board.SafetyBoard.deliver writes whole arrays when every state is taken;
    against the masked writes (every row through the mask, the reference) on random ticks with
    refused (non-finite) states, unknown robots and lost states."""
    from host.control.safety_board import SafetyBoard

    class _Masked(SafetyBoard):
        def deliver(self, t: float) -> None:  # the masked writes alone (the reference)
            if self._pending is None:
                return
            p, u, cap, coop, known, age = self._pending
            self._pending = None
            ok = known & np.isfinite(p).all(axis=1) & np.isfinite(u).all(axis=1) & np.isfinite(cap)
            self.refused += int((known & ~ok).sum())
            if self.drop is not None:
                lost = np.array([bool(ok[r]) and self.drop(r) for r in range(self.n)], dtype=bool)
                self.dropped += int(lost.sum())
                ok &= ~lost
            self.p[ok], self.u[ok], self.cap[ok], self.coop[ok] = p[ok], u[ok], cap[ok], coop[ok]
            self.known[ok] = True
            self.t_pub[ok] = t
            self.age[ok] = age[ok]

    rng = np.random.default_rng(21)
    n = 5
    fast, ref = SafetyBoard(n), _Masked(n)
    everyone = 0
    for k in range(300):
        t = 0.01 * k
        p, u = rng.normal(size=(n, 2)), rng.normal(size=(n, 2))
        if rng.random() < 0.3:
            p[int(rng.integers(n)), int(rng.integers(2))] = rng.choice([np.nan, np.inf])
        cap, coop = rng.random(n), rng.random(n) < 0.7
        known, measured = rng.random(n) < 0.9, rng.random(n) < 0.8
        lose = {int(r) for r in np.nonzero(rng.random(n) < 0.1)[0]} if k % 5 == 0 else set()
        for board in (fast, ref):
            board.drop = (lambda r, lose=lose: r in lose) if lose else None
            board.publish(p, u, cap, coop, known, measured, t)
            board.deliver(t)
        everyone += int(bool(known.all()) and np.isfinite(p).all() and not lose)
        for name in ("p", "u", "cap", "coop", "known", "t_pub", "age", "t_measured"):
            assert np.array_equal(getattr(fast, name), getattr(ref, name)), f"tick {k}: {name}"
        assert (fast.refused, fast.dropped) == (ref.refused, ref.dropped)
    assert everyone > 20 and fast.refused and fast.dropped


def test_compiled_error_delivery_writes_what_the_numpy_writes_do() -> None:
    """TeamBus._deliver_errors' compiled writes (batch_kernel daftc_deliver_errors, for an undropped
    batch with one tick and sample time) against its numpy writes (the kernel switched off), on
    random batches, subscriptions, sample times (None too) and rounds of single messages."""
    from host.team import batch_kernel
    from host.team.bus import InProcessBus
    from host.team.messages import ErrorBatch, ErrorMessage

    if batch_kernel.load() is None:
        pytest.skip("no C compiler: the numpy writes run")
    ids = list(range(1, 8))
    fast, plain = InProcessBus(ids), InProcessBus(ids)
    plain._deliver_kernel = False
    rng = np.random.default_rng(13)
    for bus in (fast, plain):
        for r in ids:
            bus.subscribe_errors(r, [s for s in ids if s != r and (s + r) % 3])
    for tick in range(1, 60):
        group = [int(s) for s in rng.choice(ids, size=int(rng.integers(1, 8)), replace=False)]
        errors = rng.normal(0.0, 1.0, (len(group), 2))
        t = None if tick % 4 == 0 else 0.01 * tick + float(rng.normal(0.0, 0.001))
        for bus in (fast, plain):
            if tick % 5 == 0:  # single messages: the numpy path on both
                for s, e in zip(group, errors.tolist(), strict=True):
                    bus.publish(ErrorMessage(s, tick, (e[0], e[1]), t))
            else:
                bus.publish(ErrorBatch(tuple(group), tick, errors.copy(), t))
            bus.deliver()
        for a, b in zip((*fast.mailbox_arrays(), fast.mailbox_times()),
                        (*plain.mailbox_arrays(), plain.mailbox_times()), strict=True):
            assert np.array_equal(a, b, equal_nan=True), f"tick {tick}"
    assert callable(fast._deliver_kernel) and fast._err_has.sum() > 10


@pytest.mark.parametrize("n", [3, 6])
def test_status_round_in_python_equals_the_array_version(n: int) -> None:
    """AgentBatch._apply_status_round_rows (small batches) against _apply_status_round (numpy) on
    random status rounds: every receiver or some, senders outside the team, a sender twice in one
    round, health going 0 and back, ζ changes; the health and ζ views, ζ_team and the changed rows
    must agree exactly."""
    from host.team.messages import StatusMessage

    robots = list(range(1, n + 1))
    team = [*robots, 90, 91]  # two members whose agents run elsewhere
    a = TeamController(robots, TeamControllerConfig(), agents="batched", team=team)
    b = TeamController(robots, TeamControllerConfig(), agents="batched", team=team)
    ba, bb = a.batch, b.batch
    assert ba is not None and bb is not None and ba.views is None
    rng = np.random.default_rng(n)
    senders = [*team, 999]  # 999: not a team member (the bus knows it, the team does not)
    for bus in (a.bus, b.bus):
        bus.position.setdefault(999, len(bus.position))
    for batch in (ba, bb):
        pos = batch.bus.position
        batch._team_col = np.array([batch.team.index(r) if r in batch.team else -1
                                    for r in sorted(pos, key=pos.get)])
    changes = 0
    for tick in range(120):
        m = int(rng.integers(0, 6))
        msgs = [StatusMessage(int(rng.choice(senders)), tick, float(rng.choice([0.0, -0.0, 0.3, 0.7])),
                              int(rng.random() < 0.8)) for _ in range(m)]
        got = None if rng.random() < 0.4 else rng.random((m, len(a.bus.position))) < 0.7
        for batch in (ba, bb):
            batch._round = lambda msgs=msgs, got=got: (msgs, got)
        want = ba._apply_status_round()
        have = bb._apply_status_round_rows()
        assert have == want, f"tick {tick}"
        assert np.array_equal(ba.health, bb.health)
        assert np.array_equal(ba.zeta.view(np.int64), bb.zeta.view(np.int64)), f"tick {tick}"  # bits
        assert [math.copysign(1.0, z) for z in ba.zeta_team] == [math.copysign(1.0, z) for z in bb.zeta_team]
        assert ba.zeta_team == bb.zeta_team, f"tick {tick}"
        changes += sum(want)
    assert changes > 5


def test_a_status_round_of_distinct_senders_is_retained_like_one_by_one() -> None:
    """The bus writes a round of distinct senders' statuses (no drop) in two array writes; every
    receiver must then hold each sender's newest status and its sample time, as when the round
    repeats a sender (written one by one), checked against a plain model of the retained topic."""
    from host.team.bus import InProcessBus
    from host.team.messages import StatusMessage

    ids = list(range(1, 6))
    bus = InProcessBus(ids)
    rng = np.random.default_rng(17)
    newest: dict[int, StatusMessage] = {}
    for tick in range(1, 80):
        senders = [int(s) for s in rng.choice(ids, size=int(rng.integers(0, 6)), replace=tick % 3 == 0)]
        for s in senders:
            m = StatusMessage(s, tick, float(rng.choice([0.0, 0.5])), int(rng.random() < 0.9),
                              None if rng.random() < 0.2 else 0.01 * tick)
            bus.publish(m)
            newest[s] = m
        bus.deliver()
        for r in ids:
            assert dict(bus.status(r)) == newest, f"tick {tick}"
        times = bus._status_time[0]
        for s, m in newest.items():
            want = math.nan if m.sample_time is None else m.sample_time
            assert (math.isnan(want) and math.isnan(times[s - 1])) or times[s - 1] == want
