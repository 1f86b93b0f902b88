"""The emulator's wiring layer (sim_robot/wiring.py) and its scenario keys."""

from __future__ import annotations

import pytest

from sim_robot.errors import ScenarioError
from sim_robot.scenario import load_scenario, parse_scenario
from sim_robot.wiring import Wiring, WiringParams, wiring_for

R = 0.033


def test_a_nominal_robot_has_no_wiring_layer() -> None:
    assert wiring_for(WiringParams(), R) is None


def test_motor_outputs_map_to_the_physical_motors() -> None:
    assert Wiring(WiringParams(swap_motors=True), R).motors(0.3, -0.1) == (-0.1, 0.3, 1.0, 1.0)
    assert Wiring(WiringParams(reverse_motor_right=True), R).motors(0.3, 0.2) == (-0.3, 0.2, 1.0, 1.0)
    # crossed connectors and the (physical) left motor's leads swapped
    w = Wiring(WiringParams(swap_motors=True, reverse_motor_left=True), R)
    assert w.motors(0.3, 0.2) == (0.2, -0.3, 1.0, 1.0)
    dr, dl, tr, tl = Wiring(WiringParams(motor_gain_left=0.9, wheel_radius_right=0.0363), R).motors(0.5, 0.5)
    assert (dr, dl, tl) == (0.5, 0.5, 0.9) and tr == pytest.approx(1.1)


def test_encoder_inputs_read_the_wheels_they_are_wired_to() -> None:
    assert Wiring(WiringParams(reverse_encoder_left=True), R).wheel_angles(1.0, 2.0) == (-1.0, 2.0)
    assert Wiring(WiringParams(swap_encoders=True), R).wheel_angles(1.0, 2.0) == (2.0, 1.0)
    # the left wheel's encoder counts backwards and is wired to the right input
    crossed = Wiring(WiringParams(swap_encoders=True, reverse_encoder_left=True), R)
    assert crossed.wheel_angles(1.0, 2.0) == (2.0, -1.0)
    left, right = Wiring(WiringParams(wheel_radius_left=2 * R), R).wheel_angles(1.0, 1.0)
    assert (left, right) == (0.5, 1.0)  # a wheel twice as big turns half as far for the same ground


def test_an_imu_rolled_180_degrees_reads_y_and_z_negated() -> None:
    w = Wiring(WiringParams(imu_rotation_deg=(180.0, 0.0, 0.0)), R)
    assert w.imu((100, 200, 16384, 1, 2, 300)) == (100, -200, -16384, 1, -2, -300)
    yawed = Wiring(WiringParams(imu_rotation_deg=(0.0, 0.0, 90.0)), R)
    assert yawed.imu((100, 0, 16384, 0, 0, 300)) == (0, -100, 16384, 0, 0, 300)


def test_the_scenario_section_parses_under_defaults_and_per_robot() -> None:
    sc = parse_scenario(
        "defaults: {wiring: {motor_gain_left: 0.9}}\n"
        "robots:\n  - {id: 1}\n  - {id: 2, wiring: {swap_motors: true, imu_rotation_deg: [0, 180, 0]}}\n")
    a, b = sc.robots
    assert a.wiring == WiringParams(motor_gain_left=0.9)
    assert b.wiring == WiringParams(motor_gain_left=0.9, swap_motors=True, imu_rotation_deg=(0.0, 180.0, 0.0))
    assert load_scenario("bringup/reversed_motor").robots[1].wiring.reverse_motor_right


@pytest.mark.parametrize(("text", "key", "words"), [
    ("robots:\n  - {id: 1, wiring: {swap_motor: true}}\n", "robots[0].wiring.swap_motor", "unknown key"),
    ("robots:\n  - {id: 1, wiring: {swap_motors: 1}}\n", "robots[0].wiring.swap_motors", "true or false"),
    ("robots:\n  - {id: 1, wiring: {motor_gain_left: 0}}\n", "robots[0].wiring", "motor_gain_left"),
    ("robots:\n  - {id: 1, wiring: {imu_rotation_deg: [0, 0]}}\n", "robots[0].wiring.imu_rotation_deg", "3"),
])
def test_bad_wiring_keys_name_the_key(text: str, key: str, words: str) -> None:
    with pytest.raises(ScenarioError) as err:
        parse_scenario(text, "s.yaml")
    assert key in str(err.value) and words in str(err.value), str(err.value)
