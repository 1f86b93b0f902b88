# Calibration scenario (tests/calibrate): varied_team (same robots) with the paper's severe fault on robot 2's left motor (70 % LOCE at t = 25 s): excluded, the team re-forms.
# Format: see sim_robot/scenario.py; the wiring keys: sim_robot/wiring.py.
name: varied_team_severe
description: "varied_team with the paper's severe fault: robot 2, left motor, 70 % LOCE at t = 25 s."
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
faults:
  - {robot: 2, wheel: left, kind: loce, loce: 0.7, at: 25.0}
