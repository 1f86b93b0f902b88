# Bring-up check scenario (daftc check, tests/check): Robot 4's encoder inputs are crossed: the right input reads the left wheel.
# Format: see sim_robot/scenario.py; the wiring keys: sim_robot/wiring.py.
name: swapped_encoders
description: "Robot 4's encoder inputs are crossed: the right input reads the left wheel."
seed: 1
duration: null
tick_ms: 10
pose: true
robots:
  - {id: 1, pose: [0.0, 0.75, 0.0]}
  - {id: 2, pose: [0.0, 0.25, 0.0]}
  - {id: 3, pose: [0.0, -0.25, 0.0]}
  - {id: 4, pose: [0.0, -0.75, 0.0], wiring: {swap_encoders: true}}
