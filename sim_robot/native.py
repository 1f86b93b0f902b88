"""The firmware's own gateway and robot logic, run natively (SITL): ``firmware/src/logic`` built
with the host's g++ into ``firmware/build/native/libdaftc_sim.so`` (``make -C firmware native``,
run by ``./run setup``; built here on first use when missing or older than its sources) and
loaded with ctypes.

The C ABI is ``firmware/native/sim_abi.cpp``: every object lives in Python-owned storage, and a
tick needs few calls: :meth:`NativeGateway.sniff` (the lockstep's view of the host's bytes),
:meth:`NativeGateway.feed`, :meth:`NativeGateway.tick` (one channel-model callback per radio
transaction), then per robot :meth:`NativeRobot.receive` and :meth:`NativeRobot.load_ack`.
"""

from __future__ import annotations

import ctypes
import os
import subprocess
import threading
from collections.abc import Callable
from functools import cache
from pathlib import Path

from protocol import messages as _defs
from sim_robot.errors import SimRobotError

ROOT = Path(__file__).resolve().parents[1]
FIRMWARE = ROOT / "firmware"
LIBRARY = FIRMWARE / "build" / "native" / "libdaftc_sim.so"
ABI_VERSION = 2
#: sources the library is built from (a newer one triggers a rebuild)
_SOURCES = (
    FIRMWARE / "native" / "sim_abi.cpp",
    *sorted((FIRMWARE / "src" / "logic").glob("*")),
    ROOT / "protocol" / "cpp" / "daftc_protocol.h",
)
#: names of the values dg_gw_counters writes, in order
GATEWAY_COUNTERS: tuple[str, ...] = (
    "ticks",
    "telemetry",
    "range_errors",
    "wrong_direction",
    "overruns",
    "deferred",
    "tick_overruns",
    "expired",
    "ack_errors",
    "tx_dropped",
    "frames",
    "crc",
    "cobs",
    "oversize",
    "truncated",
    "bad_length",
    "unknown_id",
    "version",
    "effective_retries",
    "effective_retry_delay",
    "tick_us",
    "worst_transaction_us",
    "team_size",
    "lost_deliveries",
    # radio schedule v2 (gateway.h GatewayCounters, then the emulated radio's)
    "v2_batches",
    "v2_groups",
    "v2_tx_failed",
    "v2_ticks",
    "v2_uplinks",
    "v2_bad_uplinks",
    "v2_mode",
    "v2_slots",
    "v2_packets_on_air",
    "v2_uplinks_on_air",
    "v2_last_window_us",
)
RADIO_MAX_PAYLOAD = _defs.RADIO_MAX_PAYLOAD
MAX_EVENTS = 1024
OUT_CAP = 1 << 16

#: robot index (-1: nobody listens), body_len, ack_len, retries, retry_delay, data_rate ->
#: the answer packed by :func:`pack_exchange`
ChannelFn = Callable[[int, int, int, int, int, int], int]
CHANNEL_CFUNC = ctypes.CFUNCTYPE(
    ctypes.c_int64,
    ctypes.c_int32,
    ctypes.c_int32,
    ctypes.c_int32,
    ctypes.c_int32,
    ctypes.c_int32,
    ctypes.c_int32,
)
_US_MAX = (1 << 24) - 1


def pack_exchange(attempts: int, delivered: bool, acked: bool, signal_ok: int, arrival_us: int,
                  duration_us: int) -> int:
    """The channel model's answer as the radio port reads it (sim_abi.cpp ChannelFn)."""
    return (
        min(attempts, 31)
        | (32 if delivered else 0)
        | (64 if acked else 0)
        | (128 if signal_ok else 0)
        | (min(arrival_us, _US_MAX) << 8)
        | (min(duration_us, _US_MAX) << 32)
    )


class NativeBuildError(SimRobotError):
    """The native core (firmware/build/native/libdaftc_sim.so) is missing and cannot be built,
    or does not match this checkout."""


_build_lock = threading.Lock()


def _stale() -> bool:
    if not LIBRARY.exists():
        return True
    built = LIBRARY.stat().st_mtime
    return any(p.exists() and p.stat().st_mtime > built for p in _SOURCES)


def build() -> Path:
    """Build the library with ``make -C firmware native`` if it is missing or stale."""
    with _build_lock:
        if not _stale():
            return LIBRARY
        try:
            proc = subprocess.run(
                ["make", "-s", "-C", str(FIRMWARE), "native"],
                capture_output=True,
                text=True,
                check=False,
                env={**os.environ, "MAKEFLAGS": ""},
            )
        except OSError as exc:
            raise NativeBuildError(
                f"cannot build {LIBRARY} (make -C firmware native): {exc}; run ./run setup"
            ) from exc
        if proc.returncode != 0 or not LIBRARY.exists():
            raise NativeBuildError(
                f"building {LIBRARY} failed (make -C firmware native, exit {proc.returncode}):\n"
                f"{(proc.stdout + proc.stderr).strip()[-2000:]}"
            )
        return LIBRARY


#: called every tick: no argtypes; callers pass c_void_p / c_uint64 objects, bytes and small ints
_HOT = frozenset(
    ("dg_robot_rx_ack", "dg_robot_update", "dg_gw_feed", "dg_gw_tick", "dg_sniff", "dg_gw_out_taken",
     "dg_encode_frames")
)


def _declare(lib: ctypes.CDLL) -> None:
    vp, u8p, i32p, u32p = (
        ctypes.c_void_p,
        ctypes.c_char_p,
        ctypes.POINTER(ctypes.c_int32),
        ctypes.POINTER(ctypes.c_uint32),
    )
    sz, u32, i32, u64 = ctypes.c_size_t, ctypes.c_uint32, ctypes.c_int32, ctypes.c_uint64
    sig: dict[str, tuple[list[object], object]] = {
        "dg_abi_version": ([], u32),
        "dg_schema_hash": ([], u32),
        "dg_max_robots": ([], u32),
        "dg_max_deliveries": ([], u32),
        "dg_n_counters": ([], u32),
        "dg_build_settings": ([u32p], None),
        "dg_robot_size": ([], sz),
        "dg_robot_init": ([vp, u32, u32, u32, u32], None),
        "dg_robot_set_channel": ([vp, u32], None),
        "dg_robot_receive": ([vp, u8p, u32, u32, i32p], i32),
        "dg_robot_update": ([vp, u32, i32p], None),
        "dg_robot_load_ack": ([vp, i32, i32, i32, i32, i32, i32, i32, i32, u32, u32, u32], u32),
        "dg_robot_rx_ack": ([vp, u8p, u32, u32, u8p, u32, u32, u32, i32p], i32),
        "dg_encode_frames": ([u32, u8p, u32, u32, vp, u32], u32),
        "dg_robot_ack": ([vp, vp], u32),
        "dg_robot_counters": ([vp, u32p], None),
        "dg_gw_size": ([], sz),
        "dg_gw_init": ([vp, CHANNEL_CFUNC, u32, vp, sz, i32p, vp], None),
        "dg_gw_begin": ([vp, u64], sz),
        "dg_gw_attach": ([vp, vp, u8p], i32),
        "dg_gw_out_taken": ([vp], None),
        "dg_gw_feed": ([vp, u8p, u32, u64], u32),
        "dg_gw_tick": ([vp, u64, i32p], i32),
        "dg_gw_window": ([vp, i32p], i32),
        "dg_gw_v2_slots": ([vp, vp, u32p], u32),
        "dg_gw_tick_us": ([vp], u32),
        "dg_gw_team": ([vp, vp], u32),
        "dg_gw_slot": ([vp, u32, u32p], i32),
        "dg_gw_counters": ([vp, u32p], None),
        "dg_sniffer_size": ([], sz),
        "dg_sniffer_init": ([vp], None),
        "dg_sniff": ([vp, u8p, u32, i32p, i32, u32p], i32),
    }
    for name, (args, res) in sig.items():
        fn = getattr(lib, name)
        if name not in _HOT:  # hot calls skip argtypes (their conversion costs more than the call)
            fn.argtypes = args
        fn.restype = res


@cache
def library() -> ctypes.CDLL:
    """The loaded native core (built first if needed); checked against this checkout."""
    path = build()
    try:
        lib = ctypes.CDLL(str(path))
        _declare(lib)
    except (OSError, AttributeError) as exc:
        raise NativeBuildError(f"cannot load {path}: {exc}; rebuild with make -C firmware native") from exc
    if lib.dg_abi_version() != ABI_VERSION:
        raise NativeBuildError(
            f"{path}: C ABI {lib.dg_abi_version()}, sim_robot/native.py wants {ABI_VERSION}"
        )
    if lib.dg_schema_hash() != _defs.SCHEMA_HASH:
        raise NativeBuildError(
            f"{path}: built for another protocol definition; rebuild (make -C firmware native)"
        )
    got = (ctypes.c_uint32 * 8)()
    lib.dg_build_settings(got)
    base = int.from_bytes(_defs.DEFAULT_ADDRESS_BASE, "little")
    want = (
        _defs.DEFAULT_CHANNEL,
        _defs.DEFAULT_DATA_RATE,
        _defs.DEFAULT_TICK_US,
        _defs.DEFAULT_RETRIES,
        _defs.DEFAULT_RETRY_DELAY,
        _defs.DEFAULT_FAILSAFE_MS,
        _defs.MAX_ROBOTS,
        base,
    )
    if tuple(got) != want:
        raise NativeBuildError(
            f"{path} was built with settings {tuple(got)}, protocol/definition.yaml says {want}; "
            "rebuild (make -C firmware native)"
        )
    return lib


def _storage(size: int) -> ctypes.Array[ctypes.c_uint64]:
    """Zeroed, 8-byte aligned storage of at least size bytes."""
    return (ctypes.c_uint64 * ((size + 7) // 8))()


class NativeRobot:
    """One robot's firmware logic (src/logic/robot.cpp + safety.cpp)."""

    __slots__ = ("_lib", "_load_ack", "_mem", "_receive", "_rx_ack", "_update", "_vp", "ptr", "state")

    def __init__(self, robot_id: int, failsafe_ms: int, capabilities: int, reset_status: int = 0) -> None:
        lib = library()
        self._lib = lib
        self._mem = _storage(lib.dg_robot_size())
        self.ptr = ctypes.addressof(self._mem)
        #: [motors enabled, duty_left, duty_right, status bits, stop due (millis), last seq]
        self.state = (ctypes.c_int32 * 6)()
        self._vp = ctypes.c_void_p(self.ptr)
        lib.dg_robot_init(self.ptr, robot_id, reset_status, failsafe_ms, capabilities)
        self._receive = lib.dg_robot_receive
        self._update = lib.dg_robot_update
        self._load_ack = lib.dg_robot_load_ack
        self._rx_ack = lib.dg_robot_rx_ack
        self._update(self._vp, 0, self.state)

    def set_channel(self, channel: int) -> None:
        """The radio channel it listens on (default: its build's, protocol defaults: 76)."""
        self._lib.dg_robot_set_channel(self.ptr, channel)

    def receive(self, body: bytes, now_ms: int) -> int:
        """A radio body reaches the robot at millis() = now_ms; returns the firmware's RxKind."""
        return int(self._receive(self.ptr, body, len(body), now_ms & 0xFFFFFFFF, self.state))

    def update(self, now_ms: int) -> None:
        self._update(self._vp, now_ms & 0x7FFFFFFF, self.state)

    def receive_and_ack(self, body: bytes, now_ms: int, sample: bytes, battery: int, imu_ok: bool) -> int:
        """:meth:`receive` then :meth:`load_ack` with a sample taken at now_ms, in one call.

        sample: 8 little-endian int16 (accel x y z, gyro x y z, encoder left, right).
        """
        ms = now_ms & 0x7FFFFFFF
        ok = 1 if imu_ok else 0
        return int(self._rx_ack(self._vp, body, len(body), ms, sample, battery, ok, ms, self.state))

    def load_ack(
        self,
        imu: tuple[int, int, int, int, int, int],
        encoders: tuple[int, int],
        battery: int,
        imu_ok: bool,
        sample_ms: int,
    ) -> int:
        """Build the next ACK payload (TELEMETRY, or READY before any packet) from a sample."""
        return int(
            self._load_ack(
                self.ptr, *imu, encoders[0], encoders[1], battery, 1 if imu_ok else 0, sample_ms & 0xFFFFFFFF
            )
        )

    def ack(self) -> bytes:
        buf = ctypes.create_string_buffer(RADIO_MAX_PAYLOAD)
        n = self._lib.dg_robot_ack(self.ptr, buf)
        return buf.raw[:n]

    def counters(self) -> dict[str, int]:
        out = (ctypes.c_uint32 * 3)()
        self._lib.dg_robot_counters(self.ptr, out)
        return {"rx": out[0], "bad": out[1], "stale": out[2]}


class NativeGateway:
    """The gateway's firmware logic (src/logic/gateway.cpp) on simulated ports (sim_abi.cpp)."""

    def __init__(self, channel: ChannelFn, extra_capabilities: int) -> None:
        lib = library()
        self._lib = lib
        self._mem = _storage(lib.dg_gw_size())
        self.ptr = ctypes.addressof(self._mem)
        self.max_deliveries = int(lib.dg_max_deliveries())
        self.out = (ctypes.c_uint8 * OUT_CAP)()
        self._out_view = memoryview(self.out).cast("B")
        self.deliveries = (ctypes.c_int32 * (4 * self.max_deliveries))()
        self.bodies = (ctypes.c_uint8 * (RADIO_MAX_PAYLOAD * self.max_deliveries))()
        self._bodies_view = memoryview(self.bodies).cast("B")
        self.info = (ctypes.c_int32 * 7)()
        self._channel = CHANNEL_CFUNC(channel)  # kept alive as long as the gateway
        lib.dg_gw_init(
            self.ptr, self._channel, extra_capabilities, self.out, OUT_CAP, self.deliveries, self.bodies
        )
        self._sniffer = _storage(lib.dg_sniffer_size())
        self._sniffer_ptr = ctypes.addressof(self._sniffer)
        lib.dg_sniffer_init(self._sniffer_ptr)
        self.events = (ctypes.c_int32 * (4 * MAX_EVENTS))()
        self._events_view = memoryview(self.events).cast("B").cast("i")
        self._used = ctypes.c_uint32(0)
        self._vp = ctypes.c_void_p(self.ptr)
        self._sniffer_vp = ctypes.c_void_p(self._sniffer_ptr)
        self._used_ref = ctypes.byref(self._used)
        self._encode = lib.dg_encode_frames
        self._feed = lib.dg_gw_feed
        self._tick = lib.dg_gw_tick
        self._window = lib.dg_gw_window
        self._sniff = lib.dg_sniff
        self._taken = lib.dg_gw_out_taken
        self._team_buf = (ctypes.c_uint8 * 32)()
        self._enc_buf = (ctypes.c_uint8 * (32 * _defs.MAX_ENCODED_FRAME))()
        self._enc_view = memoryview(self._enc_buf).cast("B")

    def begin(self, now_us: int) -> bytes:
        n = self._lib.dg_gw_begin(self.ptr, now_us)
        return self._take(n)

    def reset_sniffer(self) -> None:
        self._lib.dg_sniffer_init(self._sniffer_ptr)

    def attach(self, robot: NativeRobot, address: bytes) -> None:
        if self._lib.dg_gw_attach(self.ptr, robot.ptr, bytes(address)) < 0:
            raise SimRobotError("the native radio reaches at most 32 robots")

    def _take(self, n: int) -> bytes:
        if not n:
            return b""
        return self._out_view[:n].tobytes()  # the next feed/tick starts with an empty buffer

    def feed(self, data: bytes, now_us: int) -> bytes:
        """Host bytes reach the gateway at now_us (served, no tick); returns its serial output."""
        return self._take(self._feed(self._vp, data, len(data), ctypes.c_uint64(now_us)))

    def sniff(self, data: bytes) -> list[tuple[int, int, int, int]]:
        """(end offset, msg id, robot, seq) of every good frame in data, as the gateway decodes it."""
        out: list[tuple[int, int, int, int]] = []
        ev = self.events
        base = 0
        while True:
            chunk = data[base:] if base else data
            n = self._sniff(self._sniffer_vp, chunk, len(chunk), ev, MAX_EVENTS, self._used_ref)
            if n:
                v = self._events_view[: 4 * n].tolist()
                ends = v[0::4] if not base else [base + e for e in v[0::4]]
                out += zip(ends, v[1::4], v[2::4], v[3::4], strict=True)
            used = self._used.value
            if n < MAX_EVENTS or used >= len(chunk):
                return out
            base += used

    def tick(self, now_us: int) -> tuple[bytes, int, list[tuple[int, int, bytes]], int]:
        """Run the tick due at now_us: (serial output, offset of its LINK_STATS or -1,
        [(robot index, arrival us, body)], clock after the tick in us).

        When an ESTOP's extra radio tick ran before the regular one, its LINK_STATS is left out
        of the output: one tick period, one LINK_STATS (the lockstep's tick marker).
        """
        info = self.info
        n = self._tick(self._vp, ctypes.c_uint64(now_us), info)
        out_len, stats_off = info[0], info[1]
        extra_off, extra_len = info[5], info[6]
        clock = (info[3] & 0xFFFFFFFF) | ((info[4] & 0xFFFFFFFF) << 32)
        deliveries: list[tuple[int, int, bytes]] = []
        if n:
            d = self.deliveries
            bodies = self._bodies_view
            for k in range(n):
                j = 4 * k
                t = (d[j + 1] & 0xFFFFFFFF) | ((d[j + 2] & 0xFFFFFFFF) << 32)
                off = k * RADIO_MAX_PAYLOAD
                deliveries.append((d[j], t, bodies[off : off + d[j + 3]].tobytes()))
        out = self._take(out_len)
        if extra_off >= 0:
            out = out[:extra_off] + out[extra_off + extra_len :]
            stats_off -= extra_len
        return out, stats_off, deliveries, clock

    def window(self) -> tuple[bytes, int, bool, int]:
        """Radio schedule v2: the telemetry window of the batches relayed since the last one, if
        any (run after the robots got their GROUP bodies): (serial output -- TELEMETRY_V2 frames
        then the tick's LINK_STATS --, offset of that LINK_STATS or -1, whether a window ran,
        clock after it in us)."""
        info = self.info
        self._window(self._vp, info)
        clock = (info[3] & 0xFFFFFFFF) | ((info[4] & 0xFFFFFFFF) << 32)
        return self._take(info[0]), info[1], bool(info[2]), clock

    def v2_slots(self) -> tuple[list[int], int]:
        """The current v2 tick's slot owners (robot per slot, 0xFF: none) and its window's start
        (low 32 bits of the gateway's µs clock)."""
        start = ctypes.c_uint32(0)
        n = self._lib.dg_gw_v2_slots(self.ptr, self._team_buf, ctypes.byref(start))
        return list(self._team_buf[:n]), int(start.value)

    def encode_frames(self, msg_id: int, payloads: bytes, payload_len: int) -> bytes:
        """Frames of msg_id, one per payload_len bytes of payloads, by the firmware's encoder."""
        n = len(payloads) // payload_len
        m = self._encode(msg_id, payloads, payload_len, n, self._enc_buf, len(self._enc_buf))
        return self._enc_view[:m].tobytes()

    def tick_us(self) -> int:
        return int(self._lib.dg_gw_tick_us(self.ptr))

    def team(self) -> list[int]:
        n = self._lib.dg_gw_team(self.ptr, self._team_buf)
        return list(self._team_buf[:n])

    def slot(self, robot: int) -> dict[str, int] | None:
        out = (ctypes.c_uint32 * 5)()
        if not self._lib.dg_gw_slot(self.ptr, robot, out):
            return None
        return {"sent": out[0], "acked": out[1], "retries": out[2], "lost": out[3], "state": out[4]}

    def counters(self) -> dict[str, int]:
        out = (ctypes.c_uint32 * len(GATEWAY_COUNTERS))()
        self._lib.dg_gw_counters(self.ptr, out)
        return dict(zip(GATEWAY_COUNTERS, out, strict=True))
