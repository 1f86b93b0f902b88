# Bring-up check scenario (daftc check, tests/check): Robot 2's right motor has its two leads swapped: it turns backwards.
# Format: see sim_robot/scenario.py; the wiring keys: sim_robot/wiring.py.
name: reversed_motor
description: "Robot 2's right motor has its two leads swapped: it turns backwards."
seed: 1
duration: null
tick_ms: 10
pose: true
robots:
  - {id: 1, pose: [0.0, 0.75, 0.0]}
  - {id: 2, pose: [0.0, 0.25, 0.0], wiring: {reverse_motor_right: true}}
  - {id: 3, pose: [0.0, -0.25, 0.0]}
  - {id: 4, pose: [0.0, -0.75, 0.0]}
