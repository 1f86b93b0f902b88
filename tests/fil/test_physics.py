"""The physics coupling: sim_robot's robots driven by the firmware's PWM registers, their wheel
encoders and MPU-6050 fed back to the firmware, POSE frames on the serial stream."""

from __future__ import annotations

import pytest
from fil_scenarios import command, session

import protocol
from sim_robot import fil
from sim_robot.scenario import load_scenario

pytestmark = pytest.mark.usefixtures("fil_built")


def test_pwm_drives_the_physics_and_the_encoders_come_back() -> None:
    plant = fil.Plant(load_scenario("partial_fault"))
    ids = plant.ids
    s = session(ids)
    for k in range(60):
        for r in ids:
            s.send(fil.ms(30 + 10 * k), command(r, k + 1, 120, 150))
    log = fil.run_coupled(s, plant, until_ms=640)
    for r, robot in zip(ids, plant.robots, strict=True):
        assert log.pwm(r)[0][1:] == (120, 150)
        tel = [m for _, m in log.messages(protocol.Telemetry) if m.robot == r]
        last = tel[-1]
        # the plant's wheel angles now, in encoder counts; TELEMETRY is sampled <= 20 ms earlier
        want_l = robot.values[6] * robot.k_enc
        want_r = robot.values[5] * robot.k_enc
        assert want_l > 300 and want_r > want_l  # it moved, turning left
        assert abs(last.encoder_left - want_l) <= 0.05 * want_l + 5
        assert abs(last.encoder_right - want_r) <= 0.05 * want_r + 5
        assert last.gyro_z > 0  # the MPU-6050 model sees the left turn
    poses = [m for e in log.of("extra_tx") for m in protocol.FrameDecoder().feed(bytes.fromhex(e.args[0]))]
    assert {p.robot for p in poses} == set(ids)
    assert log.gateway_frames()[1]["crc"] == 0  # POSE went in between the gateway's frames


def test_coupled_runs_are_deterministic() -> None:
    sc = load_scenario("partial_fault")
    s = session([1, 2, 3, 4])
    for k in range(5):
        s.send(fil.ms(30 + 10 * k), command(2, k + 1, 100, 100))
    a = fil.run_coupled(s, fil.Plant(sc), until_ms=100)
    b = fil.run_coupled(s, fil.Plant(sc), until_ms=100)
    assert [e for e in a.events if e.kind != "end"] == [e for e in b.events if e.kind != "end"]
