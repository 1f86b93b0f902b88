"""bench/fil.py's radio-schedule figures (issue 14) on the real binaries: small, short runs.

The figures themselves are measured by ``python bench/fil.py --only-schedule``; these tests check
that the measurement counts what it says: a served robot counts, a dead one does not, and the
others do not pay for it.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _bench() -> ModuleType:
    spec = importlib.util.spec_from_file_location("bench_fil", ROOT / "bench" / "fil.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["bench_fil"] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def bench(fil_built: None) -> ModuleType:
    return _bench()


def test_two_robots_are_served_every_tick(bench: ModuleType) -> None:
    s = bench.schedule(2, 0.16)
    assert s["ticks"] == 16 - 4 - bench.SCHEDULE_WARMUP_TICKS - 1
    assert s["commands"] == 2 * s["ticks"]
    assert s["served_fraction"] == 1.0
    assert s["served_by_robot"] == [1.0, 1.0]
    assert 0.0 < s["command_to_pwm_p99_ms"] < 10.0
    assert s["command_to_pwm_median_ms"] <= s["command_to_pwm_p99_ms"]
    assert 0.0 < s["telemetry_age_p99_ms"] < 40.0


def test_a_dead_robot_is_not_served_and_the_other_still_is(bench: ModuleType) -> None:
    """v1: the dead robot is never served; the live one is served at least every other tick.

    Before the gateway's UART was set up U2X-first (firmware/README.md: simavr fed host bytes at
    half the line rate), robot 0 measured 1.0 here; at the real line rate it measures 0.5: v1's
    tick rotates its first slot, so every other tick robot 0 waits behind the dead robot's
    retries and its command lands just after the host's next tick (a v1 phase effect, one reason
    for schedule v2).  So v1 does NOT show "costs the other nothing" in this phase."""
    s = bench.schedule(2, 0.16, losses=((1, 100, 100),))
    assert s["served_by_robot"][1] == 0.0
    assert s["served_by_robot"][0] >= 0.5
    # no TELEMETRY from robot 1 ever: its age grows with the run (counted from the first tick)
    assert s["telemetry_age_p99_ms"] >= 50.0


def test_bad_team_size_is_refused(bench: ModuleType) -> None:
    with pytest.raises(SystemExit, match=r"not 1\.\.16"):
        bench._sizes("4,17")
    assert bench._sizes("4, 8,") == [4, 8]


def test_v2_schedule_on_the_real_images_commands_every_robot_every_tick(bench: ModuleType) -> None:
    """Radio schedule v2 (COMMAND_BATCH -> GROUP broadcast -> UPLINK slots) with gateway.elf and
    robot.elf: every command of every counted tick reaches its robot's PWM within the tick, and
    every robot's TELEMETRY_V2 reaches the host within it.  (At 16 robots the targets are NOT met
    on these images, firmware/README.md: the gateway's CPU is the limit.)"""
    s = bench.schedule(4, 0.2, v2=True)
    assert s["commands"] == 4 * s["ticks"]
    # at 4 robots the issue's targets hold (issue 14's third round: the robot's failsafe no
    # longer trips when millis() ticks inside its loop, the window gives the robots time to
    # sample before their slot and hears the last slot): measured 1.0, 1.91 ms, 11 ms
    assert s["served_fraction"] == 1.0
    assert s["command_to_pwm_p99_ms"] is not None and 0.0 < s["command_to_pwm_p99_ms"] <= 2.0
    assert s["telemetry_age_p99_ms"] is not None and s["telemetry_age_p99_ms"] <= 12.0


def test_v2_a_dead_robot_costs_the_others_nothing(bench: ModuleType) -> None:
    """Robot 2 of 4 dead: it is never served; everybody else, robot 3 (its GROUP packet-mate,
    whose slot is the last) included, is served in every counted tick, as with robot 2 alive.

    This was a strict xfail until issue 14's third round: the gateway closed its telemetry window
    one slot after the last slot's nominal start, while the robots time their slots from when
    they READ the GROUP (poll latency) and start their radio ahead of it, so the last slot's
    UPLINK landed after the window; with robot 2 alive the gateway happened to be still busy
    relaying robot 2's frame and read robot 3's late; with robot 2 dead it was idle and closed
    the window first (firmware/README.md; radio_v2.h WINDOW_GUARD_US)."""
    dead = bench.schedule(4, 0.2, v2=True, losses=((2, 100, 100),))
    assert dead["served_by_robot"][2] == 0.0
    assert [dead["served_by_robot"][r] for r in (0, 1, 3)] == [1.0, 1.0, 1.0]


def test_v2_uplink_slots_give_the_same_event_log_with_one_and_two_threads(bench: ModuleType) -> None:
    """In schedule v2 the robots transmit (uplink slots), so a robot's radio touches the gateway's
    core.  Those chunks run in robot order whatever the thread count (harness.c,
    any_robot_transmitting); two robots doing it from two threads at once corrupted the gateway's
    timer list (SIGSEGV under load)."""
    from sim_robot import fil

    script, _ = bench.traffic_v2(4, 0.12)
    script.loss(0, 2, 100, 100)
    script.loss(0, 1, 20, 20)
    one = fil.run(script, robots=4, until_ms=170, seed=3, threads=1)
    two = fil.run(script, robots=4, until_ms=170, seed=3, threads=2)
    events = [e for e in one.events if e.kind != "end"]
    assert events == [e for e in two.events if e.kind != "end"]
    assert any(e.kind == "radio" and e.args[0] == "sent" for e in events)


def test_stack_headroom_is_measured_with_the_canary_on_the_16_robot_v2_run(bench: ModuleType) -> None:
    """Issue 14's RAM target, measured: the canary boot.cpp paints over free RAM, read by the
    harness at the run's end (`stack <mcu> unused=<n>`), leaves >= 400 B on the gateway after a
    16-robot schedule-v2 run with a dead robot (the window's and the relay's deepest paths run),
    and on every robot.  Measured 512 B (gateway, 1 205 B static) and 940 B (robot)."""
    s = bench.schedule(16, 0.12, v2=True, losses=((3, 100, 100),))
    assert s["stack_unused_gateway"] is not None and s["stack_unused_gateway"] >= 400
    assert s["stack_unused_robot_min"] is not None and s["stack_unused_robot_min"] >= 400
    # and the figure is a measurement, not a constant: it is below the RAM the static data leaves
    assert s["stack_unused_gateway"] < 2048 - 1100
