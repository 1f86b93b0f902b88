"""Benchmark the Python codec: encode and stream-decode throughput, against pymavlink, and COBS.

    python bench/codec.py [--frames N] [--repeats R] [--json]

For COMMAND (16-byte frames) and TELEMETRY (30-byte frames) it measures
``protocol.encode_frame`` and ``FrameDecoder.feed`` over a stream of N
back-to-back frames fed in 4 KiB chunks (the way a serial port delivers
them).  In the same process it measures pymavlink parsing a stream of
MAVLink 2 RAW_IMU messages (about 40 bytes each) with ``parse_buffer``, the
baseline.  Each figure is the median of R repeats, in frames per second.
Target: decode at least 2x pymavlink's rate.

COBS: the byte stuffing alone, per raw frame (version | id | payload | CRC) of the COMMAND and
TELEMETRY streams, two ways: PyPI's ``cobs`` package (C extension; what protocol/framing.py uses)
and the hand-written Python protocol/framing.py had before it (kept below, as the comparison;
it gives the same bytes on every frame daftc sends).  In ns per frame.

The fixed reference workload (bench/reference.py) is timed in the same run: divide a figure by
``reference_ms`` to compare runs on other machines or under other load.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import protocol
from bench.reference import reference_workload
from protocol.errors import CobsError

CHUNK = 4096


def _median_rate(fn: Callable[[], int], repeats: int) -> float:
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        n = fn()
        rates.append(n / (time.perf_counter() - t0))
    return statistics.median(rates)


def _chunks(stream: bytes) -> list[bytes]:
    return [stream[i : i + CHUNK] for i in range(0, len(stream), CHUNK)]


def _command(i: int) -> protocol.Command:
    return protocol.Command(robot=i % 12, seq=i & 0xFFFF, duty_left=(i % 511) - 255,
                            duty_right=255 - (i % 511), flags=1, expiry_ms=100)


def _telemetry(i: int) -> protocol.Telemetry:
    return protocol.Telemetry(robot=i % 12, seq=i & 0xFF, timestamp_ms=(10 * i) & 0xFFFF,
                              last_command_seq=i & 0xFFFF, accel_x=i % 3000 - 1500, accel_y=-(i % 700),
                              accel_z=16384, gyro_x=i % 50, gyro_y=-3, gyro_z=(i * 7) % 2000 - 1000,
                              encoder_left=(i * 3) % 65536 - 32768, encoder_right=(i * 5) % 65536 - 32768,
                              battery=148, status=0x10)


def bench_ours(make: Callable[[int], protocol.Message], n: int, repeats: int) -> dict[str, float]:
    msgs = [make(i) for i in range(n)]
    stream = b"".join(protocol.encode_frame(m) for m in msgs)
    chunks = _chunks(stream)

    def encode() -> int:
        for m in msgs:
            protocol.encode_frame(m)
        return n

    def decode() -> int:
        dec = protocol.FrameDecoder()
        got = 0
        for c in chunks:
            got += len(dec.feed(c))
        assert got == n and dec.errors == 0
        return got

    return {
        "frame_bytes": len(stream) / n,
        "encode_fps": _median_rate(encode, repeats),
        "decode_fps": _median_rate(decode, repeats),
    }


# -- the hand-written COBS protocol/framing.py had (short path for frames under 254 bytes) ------------

_CODE = tuple(bytes((k + 1,)) for k in range(0xFE))


def handwritten_cobs_encode(data: bytes) -> bytes:
    if len(data) < 0xFE:  # no block can reach 254 bytes: one code per zero-delimited part
        return b"".join([_CODE[len(part)] + part for part in data.split(b"\x00")])
    out = bytearray()
    for part in data.split(b"\x00"):
        while len(part) >= 0xFE:
            out.append(0xFF)
            out += part[:0xFE]
            part = part[0xFE:]
        out.append(len(part) + 1)
        out += part
    return bytes(out)


def handwritten_cobs_decode(data: bytes) -> bytes:
    n = len(data)
    if n < 0xFF:  # no 0xFF code can fit: the codes become the zeros, the first is dropped
        buf = bytearray(data)
        i = 0
        while i < n:
            code = buf[i]
            if code == 0:
                raise CobsError(f"COBS: zero byte at offset {i} inside a frame")
            end = i + code
            if end > n:
                raise CobsError(f"COBS: block at offset {i} claims {code - 1} bytes, {n - i - 1} left")
            buf[i] = 0
            i = end
        return bytes(buf[1:])
    out = bytearray()
    i = 0
    while i < n:
        code = data[i]
        if code == 0:
            raise CobsError(f"COBS: zero byte at offset {i} inside a frame")
        end = i + code
        if end > n:
            raise CobsError(f"COBS: block at offset {i} claims {code - 1} bytes, {n - i - 1} left")
        out += data[i + 1 : end]
        i = end
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)


def bench_cobs(make: Callable[[int], protocol.Message], n: int, repeats: int) -> dict[str, float]:
    """ns per raw frame: encode and decode, the ``cobs`` package against the hand-written one."""
    raws = [protocol.cobs_decode(protocol.encode_frame(make(i))[:-1]) for i in range(n)]
    encoded = [protocol.cobs_encode(r) for r in raws]
    assert [handwritten_cobs_encode(r) for r in raws] == encoded  # the same bytes on the wire
    assert [handwritten_cobs_decode(e) for e in encoded] == raws
    impls = {
        "package": (protocol.cobs_encode, protocol.cobs_decode),
        "handwritten": (handwritten_cobs_encode, handwritten_cobs_decode),
    }
    out: dict[str, float] = {}
    for name, (enc, dec) in impls.items():
        out[f"{name}_encode_ns"] = 1e9 / _median_rate(lambda enc=enc: len([enc(r) for r in raws]), repeats)
        out[f"{name}_decode_ns"] = 1e9 / _median_rate(lambda dec=dec: len([dec(e) for e in encoded]), repeats)
    out["encode_speedup"] = out["handwritten_encode_ns"] / out["package_encode_ns"]
    out["decode_speedup"] = out["handwritten_decode_ns"] / out["package_decode_ns"]
    return out


def bench_pymavlink(n: int, repeats: int) -> dict[str, float]:
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink.dialects.v20 import common as mavlink2

    sender = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    packets = [
        sender.raw_imu_encode(i * 1000, i % 3000 - 1500, -(i % 700), 16384, i % 50, -3, (i * 7) % 2000 - 1000,
                              1, 2, 3, 0, 25).pack(sender)
        for i in range(n)
    ]
    stream = b"".join(packets)
    chunks = _chunks(stream)

    def decode() -> int:
        mav = mavlink2.MAVLink(None)
        got = 0
        for c in chunks:
            got += len(mav.parse_buffer(c) or ())
        assert got == n, got
        return got

    return {"frame_bytes": len(stream) / n, "decode_fps": _median_rate(decode, repeats)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=20000, help="frames per stream (default 20000)")
    parser.add_argument("--repeats", type=int, default=7, help="repeats; the median is reported (default 7)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    args = parser.parse_args(argv)
    if args.frames < 1 or args.repeats < 1:
        parser.error("--frames and --repeats must be >= 1")
    ref_before = reference_workload()
    base = bench_pymavlink(args.frames, args.repeats)
    results = {
        "COMMAND": bench_ours(_command, args.frames, args.repeats),
        "TELEMETRY": bench_ours(_telemetry, args.frames, args.repeats),
    }
    for r in results.values():
        r["decode_ratio_vs_pymavlink"] = r["decode_fps"] / base["decode_fps"]
    cobs_results = {
        "COMMAND": bench_cobs(_command, args.frames, args.repeats),
        "TELEMETRY": bench_cobs(_telemetry, args.frames, args.repeats),
    }
    ref_after = reference_workload()
    report = {
        "python": platform.python_version(),
        "frames": args.frames,
        "repeats": args.repeats,
        "baseline": {"pymavlink_raw_imu": base},
        "daftc": results,
        "target_decode_ratio": 2.0,
        "cobs": cobs_results,
        "reference": {"before": ref_before, "after": ref_after},
    }
    if args.json:
        print(json.dumps(report, indent=1))
        return 0
    print(f"codec throughput, median of {args.repeats} x {args.frames} frames, Python {report['python']}")
    print(f"{'stream':<28} {'bytes/frame':>11} {'encode fr/s':>12} {'decode fr/s':>12} {'vs pymavlink':>12}")
    print(f"{'pymavlink MAVLink2 RAW_IMU':<28} {base['frame_bytes']:>11.1f} {'-':>12} "
          f"{base['decode_fps']:>12,.0f} {1.0:>11.2f}x")
    for name, r in results.items():
        print(f"{'daftc ' + name:<28} {r['frame_bytes']:>11.1f} {r['encode_fps']:>12,.0f} "
              f"{r['decode_fps']:>12,.0f} {r['decode_ratio_vs_pymavlink']:>11.2f}x")
    print(f"\nCOBS alone, ns per raw frame (median of {args.repeats} x {args.frames})")
    print(f"{'frames':<12} {'cobs pkg enc':>12} {'by hand enc':>12} {'speedup':>8} "
          f"{'cobs pkg dec':>12} {'by hand dec':>12} {'speedup':>8}")
    for name, c in cobs_results.items():
        print(f"{name:<12} {c['package_encode_ns']:>12.0f} {c['handwritten_encode_ns']:>12.0f} "
              f"{c['encode_speedup']:>7.1f}x {c['package_decode_ns']:>12.0f} "
              f"{c['handwritten_decode_ns']:>12.0f} "
              f"{c['decode_speedup']:>7.1f}x")
    print(f"\nreference workload (bench/reference.py): {ref_before['reference_ms']:.1f} ms before, "
          f"{ref_after['reference_ms']:.1f} ms after (median of {ref_before['repeats']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
