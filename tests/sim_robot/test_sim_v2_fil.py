"""The emulator's radio-schedule-v2 timing model against the firmware in the loop: the same
host traffic (bench/fil.py's traffic_v2: 4 robots, COMMAND_BATCH every 10 ms) through the
emulator and through gateway.elf + robot.elf in simavr, on a short run.

The emulator runs the same v2 logic but no CPU time (firmware/README.md: on the ATmega328 the
gateway's CPU is what limits v2), so it is the lower bound of the images' timing: it must agree
on WHO is served and in which slot order, be no later than the images anywhere, and the gap --
the CPU time the emulator leaves out -- must stay bounded.  The figures are printed (``-s``).
"""

from __future__ import annotations

import importlib.util
import statistics
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest

import protocol
from host.link.session import batch_frames
from protocol.messages import TelemetryV2
from protocol.radio_v2 import SLOT_US, UPLINK_SIZE
from sim_robot.faults import FaultSchedule
from sim_robot.gateway import Gateway
from sim_robot.physics import RobotState
from sim_robot.world import RobotSpec

ROOT = Path(__file__).resolve().parents[2]
ROBOTS = 4
SECONDS = 0.2
SERIAL_BYTE_US = 10  # 1 Mbaud 8N1
UPLINK_AIR_US = 165  # 32 bytes at 2 Mbps (radio_timing.cpp)
TELEMETRY_V2_FRAME = 37  # bytes on the serial line (31 payload + header, CRC, COBS, delimiter)
#: the CPU time the emulator does not model, at most (measured 2026-12-17 on these images,
#: printed by the test: command -> PWM 1.9-2.2 ms later than the emulator, the first TELEMETRY_V2
#: 2.9 ms and each later slot 0.44 ms more -- the gateway needs ~0.8 ms per relayed TELEMETRY_V2,
#: longer than a 360 us slot; firmware/README.md).  A leaner firmware shrinks these; a slower one
#: or an emulator that got later than the images fails here.
MAX_PWM_GAP_MS = 3.0
MAX_TELEMETRY_GAP_MS = 3.5
MAX_TELEMETRY_GAP_PER_SLOT_MS = 0.6


def _bench() -> ModuleType:
    spec = importlib.util.spec_from_file_location("bench_fil_v2cmp", ROOT / "bench" / "fil.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["bench_fil_v2cmp"] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def bench() -> ModuleType:
    for args in (["-C", "firmware"], ["-C", "firmware/simavr"]):
        r = subprocess.run(["make", *args], cwd=ROOT, capture_output=True, text=True, check=False)
        assert r.returncode == 0, r.stdout + r.stderr
    return _bench()


def _fil(bench: ModuleType) -> tuple[dict[int, dict[int, float]], dict[int, dict[int, float]], list[int]]:
    """Per host tick and robot: command -> PWM (ms) and TELEMETRY_V2 frame end after the tick's
    start (ms), on the images; and the counted ticks."""
    from sim_robot import fil

    script, sent = bench.traffic_v2(ROBOTS, SECONDS)
    log = fil.run(script, robots=ROBOTS, until_ms=SECONDS * 1000 + 50, seed=1, threads=2)
    n_ticks = int(SECONDS * 100) - 4
    start = [fil.ms(40 + 10 * k) for k in range(n_ticks + 1)]
    counted = list(range(bench.SCHEDULE_WARMUP_TICKS, n_ticks - 1))
    pwm: dict[int, dict[int, float]] = {k: {} for k in counted}
    for i, (end_cycle, c) in enumerate(sent):
        k = i // ROBOTS
        if k not in pwm:
            continue
        hits = [cy for cy, left, right in log.pwm(c.robot)
                if (left, right) == (c.duty_left, c.duty_right) and end_cycle <= cy < start[k + 1]]
        if hits:
            pwm[k][c.robot] = (hits[0] - end_cycle) / fil.CYCLES_PER_MS
    tel: dict[int, dict[int, float]] = {k: {} for k in counted}
    for cy, m in log.messages(TelemetryV2):
        for k in counted:
            if start[k] <= cy < start[k + 1]:
                tel[k].setdefault(m.robot, (cy - start[k]) / fil.CYCLES_PER_MS)  # type: ignore[attr-defined]
    return pwm, tel, counted


def _emulator(bench: ModuleType, counted: list[int]) -> tuple[dict[int, dict[int, float]],
                                                              dict[int, dict[int, float]]]:
    """The same per-tick figures from the emulator on the same traffic (no radio loss)."""
    specs = [RobotSpec(a, RobotState(0.0, 0.5 * a, 0.0, 0.0, 0.0)) for a in range(ROBOTS)]
    gw = Gateway(specs, FaultSchedule(()), 1)
    gw.receive(gw.config_frame(list(range(ROBOTS))))
    gw.read()
    deliveries: list[tuple[int, int, bytes]] = []
    native_tick = gw.native.tick

    def recorded(now_us: int) -> tuple[bytes, int, list[tuple[int, int, bytes]], int]:
        out = native_tick(now_us)
        deliveries.extend(out[2])
        return out

    gw.native.tick = recorded  # type: ignore[method-assign]
    pwm: dict[int, dict[int, float]] = {}
    tel: dict[int, dict[int, float]] = {}
    gw.advance_to(40_000)  # the images' host tick k starts at 40 + 10 k ms
    for k in range(max(counted) + 1):
        t0 = 40_000 + 10_000 * k
        assert gw.now_us == t0
        cmds = [protocol.Command(robot=r, seq=k + 1, duty_left=30 + (k % 100),
                                 duty_right=-(30 + (k % 50)), flags=int(protocol.CommandFlags.ENABLE),
                                 expiry_ms=100) for r in range(ROBOTS)]
        frames = b"".join(batch_frames(cmds, None))
        deliveries.clear()
        gw.receive(frames)
        gw.tick()
        msgs = protocol.FrameDecoder().feed(gw.read())
        owners, ws = gw.native.v2_slots()
        batch_end = t0 + len(frames) * SERIAL_BYTE_US
        idx = sorted(gw.robots)
        pwm[k] = {idx[i]: (t - batch_end) / 1000 for i, t, _ in deliveries}
        start = (ws - t0) % (1 << 32)
        tel[k] = {}
        for m in msgs:
            if isinstance(m, TelemetryV2):
                slot = owners.index(m.robot)
                read = start + slot * SLOT_US + UPLINK_AIR_US
                tel[k][m.robot] = (read + TELEMETRY_V2_FRAME * SERIAL_BYTE_US) / 1000
    return pwm, tel


def test_the_emulators_v2_timing_is_the_lower_bound_of_the_images(bench: ModuleType) -> None:
    assert UPLINK_SIZE == 32
    fil_pwm, fil_tel, counted = _fil(bench)
    emu_pwm, emu_tel = _emulator(bench, counted)
    served_fil = sum(len(fil_tel[k]) for k in counted)
    applied_fil = sum(len(fil_pwm[k]) for k in counted)
    # the emulator (no loss, no CPU time) serves every robot every tick
    assert all(sorted(emu_tel[k]) == list(range(ROBOTS)) for k in counted)
    assert all(sorted(emu_pwm[k]) == list(range(ROBOTS)) for k in counted)
    gaps_pwm: list[float] = []
    gaps_tel: list[float] = []
    by_slot: dict[int, list[float]] = {}
    for k in counted:
        # the same slot order: robots' TELEMETRY_V2 leave in the order of their slots (batch order)
        order = sorted(fil_tel[k], key=fil_tel[k].__getitem__)
        assert order == sorted(order), (k, fil_tel[k])
        for r, t in fil_pwm[k].items():
            gaps_pwm.append(t - emu_pwm[k][r])
        for r, t in fil_tel[k].items():
            gap = t - emu_tel[k][r]
            gaps_tel.append(gap)
            by_slot.setdefault(r, []).append(gap)  # robot r has slot r (batch order, 4 slots)
            assert gap <= MAX_TELEMETRY_GAP_MS + MAX_TELEMETRY_GAP_PER_SLOT_MS * r, (k, r, gap)
    # 0.1 ms: the harness's chunk resolution (bench/fil.py)
    assert gaps_pwm and min(gaps_pwm) >= -0.1, gaps_pwm
    assert gaps_tel and min(gaps_tel) >= -0.1, gaps_tel
    assert max(gaps_pwm) <= MAX_PWM_GAP_MS, gaps_pwm
    slots = ", ".join(f"slot {r} {statistics.median(g):.2f}" for r, g in sorted(by_slot.items()))
    print(f"\nv2 emulator vs images, {len(counted)} ticks x {ROBOTS} robots: images applied "
          f"{applied_fil}, relayed {served_fil} TELEMETRY_V2 (emulator: all {len(counted) * ROBOTS}); "
          f"command->PWM gap median {statistics.median(gaps_pwm):.2f} ms (max {max(gaps_pwm):.2f}); "
          f"TELEMETRY_V2 gap median by slot (ms): {slots}")
    # the images serve most of it (their CPU budget is the limit; firmware/README.md)
    assert applied_fil >= len(counted) * ROBOTS // 2 and served_fil >= len(counted) * ROBOTS // 2
