# Calibration scenario (tests/calibrate, docs/bringup.md): the paper's mission (fault_free) flown by a team that is merely different from the nominal robot: per-wheel motor gain up to +-15 % and per-wheel friction +-15 % (robots 2 and 3), per-robot chassis mass, wheel radius and friction.  Without a calibration its healthy robots look faulty.
# Format: see sim_robot/scenario.py; the wiring keys: sim_robot/wiring.py.
name: varied_team
description: "The paper's fault-free mission with per-wheel (+-15 % gain and friction) and per-robot (mass, wheel radius, friction) variance."
seed: 1
duration: 60.0
tick_ms: 10
pose: true
robots:
  - {id: 1, pose: [0.0, 0.75, 0.0], wiring: {motor_gain_right: 1.12, motor_gain_left: 0.90},
     params: {m_c: 0.92, motor: {b_viscous: 1.4e-4, tau_coulomb: 2.4e-3}}}
  - {id: 2, pose: [0.0, 0.25, 0.0], wiring: {motor_gain_right: 0.86, motor_gain_left: 1.0},
     params: {m_c: 0.70, r: 0.0322, motor_left: {b_viscous: 1.15e-4, tau_coulomb: 1.7e-3}}}
  - {id: 3, pose: [0.0, -0.25, 0.0], wiring: {motor_gain_right: 1.0, motor_gain_left: 1.15, wheel_radius_left: 0.0337},
     params: {m_c: 0.88, motor_right: {b_viscous: 0.85e-4, tau_coulomb: 2.3e-3}}}
  - {id: 4, pose: [0.0, -0.75, 0.0], wiring: {motor_gain_right: 0.92, motor_gain_left: 1.08},
     params: {r: 0.0338, motor: {tau_coulomb: 2.6e-3, b_viscous: 0.8e-4}}}
