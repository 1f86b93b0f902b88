# Bring-up check scenario (daftc check, tests/check): Robot 2's left motor is 10 % weaker than its right (per-wheel motor constants); a healthy robot for daftc check (the calibration's case).
# Format: see sim_robot/scenario.py; the wiring keys: sim_robot/wiring.py.
name: weak_motor
description: "Robot 2's left motor is 10 % weaker than its right (per-wheel motor constants); a healthy robot for daftc check (the calibration's case)."
seed: 1
duration: null
tick_ms: 10
pose: true
robots:
  - {id: 1, pose: [0.0, 0.75, 0.0]}
  - {id: 2, pose: [0.0, 0.25, 0.0], wiring: {motor_gain_left: 0.9}}
  - {id: 3, pose: [0.0, -0.25, 0.0]}
  - {id: 4, pose: [0.0, -0.75, 0.0]}
