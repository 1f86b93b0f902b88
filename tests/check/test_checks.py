"""daftc check end to end against emulated robots with known defects (sim://bringup/NAME, lockstep):
a healthy team passes every check; each planted defect fails exactly the check that names it."""

from __future__ import annotations

from functools import cache

import pytest

from host.check.result import GATEWAY, CheckResult
from host.check.run import CheckReport, run_checks
from host.config import parse_lab_config

TEAM = "robots: [1, 2, 3, 4]\n"


@cache
def _report(scenario: str, extra: str = "") -> CheckReport:
    return run_checks(parse_lab_config(TEAM + extra), f"sim://bringup/{scenario}")


def _failed(report: CheckReport) -> list[tuple[int, str]]:
    return [(r.robot, r.check) for r in report.failed]


@pytest.mark.parametrize("scenario", ["healthy", "weak_motor"])
def test_a_healthy_team_passes_every_check(scenario: str) -> None:
    report = _report(scenario)
    assert report.ok, "\n".join(r.line() for r in report.failed)
    # one verdict per robot and check, plus the gateway's versions line
    per_robot = {"answers", "versions", "battery", "imu.alive", "imu.gyro_bias", "imu.gravity", "wheels",
                 "failsafe"}
    for r in (1, 2, 3, 4):
        assert {c.check for c in report.results if c.robot == r} == per_robot
    assert [c.check for c in report.results if c.robot == GATEWAY] == ["versions"]
    answers = [c for c in report.results if c.check == "answers"]
    assert all("link 100%" in c.why and "round trip p90 20 ms" in c.why for c in answers)


DEFECTS = [
    # scenario, robot, check, words of the diagnosis, words of the fix
    ("reversed_motor", 2, "wheels", "the right motor turns backwards", "swap the right motor's two leads"),
    ("swapped_motors", 3, "wheels", "the right output drives the LEFT motor", "swap the two motors'"),
    ("reversed_encoder", 2, "wheels", "the left encoder counts backwards", "swap the left encoder's A and B"),
    ("swapped_encoders", 4, "wheels", "the right encoder input reads the LEFT", "swap the two encoders'"),
    ("imu_upside_down", 1, "imu.gravity", "along -z, 179", "mounted upside down"),
    ("low_battery", 3, "battery", "5.20 V, below 5.50 V", "charge or replace"),
    ("gyro_bias", 2, "imu.gyro_bias", "z +0.1000 rad/s: |z| above 0.05", "power-cycle"),
    ("slow_failsafe", 4, "failsafe", "no failsafe", "DAFTC_FAILSAFE_MS"),
]


@pytest.mark.parametrize(("scenario", "robot", "check", "diagnosis", "fix"), DEFECTS,
                         ids=[d[0] for d in DEFECTS])
def test_each_planted_defect_is_named_on_its_robot_alone(
        scenario: str, robot: int, check: str, diagnosis: str, fix: str) -> None:
    report = _report(scenario)
    assert _failed(report) == [(robot, check)], "\n".join(r.line() for r in report.failed)
    bad = report.failed[0]
    assert diagnosis in bad.why and fix in bad.fix, bad.line()
    assert "FAIL" in bad.line() and f"robot {robot}" in bad.line()


def test_an_upside_down_imu_does_not_also_blame_the_wheels() -> None:
    """The spin's yaw is read about the measured vertical, so only imu.gravity fails."""
    report = _report("imu_upside_down")
    wheels = next(c for c in report.results if c.robot == 1 and c.check == "wheels")
    assert wheels.ok, wheels.line()


def test_a_failsafe_slower_than_the_bound_fails_with_its_time() -> None:
    """The 500 ms firmware is caught within a longer hold too, with the measured trip time."""
    report = _report("slow_failsafe", "checks: {max_failsafe_ms: 400.0}\n")
    bad = [c for c in report.failed if c.check == "failsafe"]
    assert [c.robot for c in bad] == [4]
    assert "no failsafe" in bad[0].why  # 500 ms > the 400 ms bound + 100 ms of hold
    healthy = next(c for c in report.results if c.robot == 1 and c.check == "failsafe")
    ms = float(healthy.why.split("latched ")[1].split(" ms")[0])
    assert 100 <= ms <= 140, healthy.why  # firmware 100 ms + the sample's age


def test_a_robot_that_is_not_there_fails_answers_and_everything_that_needs_it() -> None:
    report = run_checks(parse_lab_config("robots: [1, 2, 3, 4, 5]\n"), "sim://bringup/healthy",
                        ("answers", "battery", "wheels"))
    failed = _failed(report)
    assert failed == [(5, "answers"), (5, "battery"), (5, "wheels")]
    assert "no TELEMETRY" in report.failed[0].why and "switched on" in report.failed[0].fix


def test_a_battery_floor_from_the_config_is_applied() -> None:
    report = run_checks(parse_lab_config(TEAM + "checks: {min_battery_v: 6.5}\n"), "sim://bringup/healthy",
                        ("battery",))
    assert _failed(report) == [(r, "battery") for r in (1, 2, 3, 4)]


def test_an_expected_build_id_that_differs_fails_the_gateway() -> None:
    report = run_checks(parse_lab_config(TEAM + 'checks: {build_id: "1a2b3c4d"}\n'), "sim://bringup/healthy",
                        ("versions",))
    assert _failed(report) == [(GATEWAY, "versions")]
    assert "expected build 0x1A2B3C4D" in report.failed[0].why
    same = run_checks(parse_lab_config(TEAM + 'checks: {build_id: "00000000"}\n'), "sim://bringup/healthy",
                      ("versions",))
    assert same.ok


def test_no_gateway_is_one_failed_verdict_not_a_crash() -> None:
    report = run_checks(parse_lab_config(TEAM), "sim://no_such_scenario", ("answers",))
    assert not report.ok and _failed(report) == [(GATEWAY, "answers")]
    assert "no_such_scenario" in report.failed[0].why


def test_only_selected_families_run_and_a_quick_subset_turns_no_wheel() -> None:
    report = run_checks(parse_lab_config(TEAM), "sim://bringup/reversed_motor", ("answers", "battery", "imu"))
    assert report.ok  # the wheel defect is invisible without spinning
    assert {c.check.split(".")[0] for c in report.results} == {"answers", "battery", "imu"}


def test_the_line_format_names_robot_check_verdict_why_and_fix() -> None:
    line = CheckResult(3, "battery", False, "5.20 V, below 5.50 V", "charge it").line()
    assert line.startswith("robot 3") and " FAIL " in line and line.endswith("-- fix: charge it")
    assert CheckResult(GATEWAY, "versions", True, "v1").line().startswith("gateway")


def test_over_a_lockstep_stream_the_checks_run_and_the_failsafe_is_refused_not_faked() -> None:
    """sim://...?clock=host is the lockstep stream daftc sim serves: the gateway ticks on new
    commands only, so command loss cannot be staged there; the failsafe check says so and fails."""
    report = run_checks(parse_lab_config(TEAM), "sim://bringup/reversed_motor?clock=host",
                        ("answers", "wheels", "failsafe"), clock="lockstep")
    failed = _failed(report)
    assert (2, "wheels") in failed and [c for c in failed if c[1] == "answers"] == []
    assert sorted(r for r, c in failed if c == "failsafe") == [1, 2, 3, 4]
    assert all("cannot be tested" in c.why for c in report.failed if c.check == "failsafe")


def _spin_counts(report: CheckReport, robot: int) -> tuple[int, int]:
    """(right spin's right encoder count, left spin's left encoder count) from the wheels line."""
    why = next(c.why for c in report.results if c.robot == robot and c.check == "wheels")
    right = int(why.split("right spin: encoder R ")[1].split(" ")[0])
    left = int(why.split("left spin: encoder R ")[1].split(" L ")[1].split(",")[0])
    return right, left


def test_per_wheel_motor_constants_reach_the_encoders() -> None:
    """weak_motor: robot 2's left motor drives 10 % weaker; its left spin counts ~10 % less than its
    right (robot 1, as built, counts the same both ways)."""
    report = _report("weak_motor")
    r1, l1 = _spin_counts(report, 1)
    r2, l2 = _spin_counts(report, 2)
    assert abs(l1 - r1) <= 2 and r2 == r1
    assert 0.85 < l2 / r2 < 0.93, (r2, l2)


def test_a_damaging_line_costs_frames_not_verdicts() -> None:
    """Through a seeded hostile line (flipped, lost, doubled bytes, garbage) the checks still pass the
    healthy robots and name the planted defect alone."""
    url = "hostile:flip=1e-4,drop=1e-3,dup=1e-3,garbage=0.02,seed=7:sim://bringup/swapped_motors"
    report = run_checks(parse_lab_config(TEAM), url)
    assert _failed(report) == [(3, "wheels")], "\n".join(r.line() for r in report.failed)
    assert "motor connectors crossed" in report.failed[0].why


def test_a_lossy_radio_fails_answers_with_its_measured_quality() -> None:
    report = run_checks(parse_lab_config(TEAM), "sim://lossy_link", ("answers",))
    assert report.failed and all(c.check == "answers" and "below 90%" in c.why for c in report.failed)
