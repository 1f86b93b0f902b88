# Bring-up check scenario (daftc check, tests/check): Robot 3's motor connectors are crossed: the right output drives the left motor.
# Format: see sim_robot/scenario.py; the wiring keys: sim_robot/wiring.py.
name: swapped_motors
description: "Robot 3's motor connectors are crossed: the right output drives the left motor."
seed: 1
duration: null
tick_ms: 10
pose: true
robots:
  - {id: 1, pose: [0.0, 0.75, 0.0]}
  - {id: 2, pose: [0.0, 0.25, 0.0]}
  - {id: 3, pose: [0.0, -0.25, 0.0], wiring: {swap_motors: true}}
  - {id: 4, pose: [0.0, -0.75, 0.0]}
