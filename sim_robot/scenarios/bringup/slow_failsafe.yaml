# Bring-up check scenario (daftc check, tests/check): Robot 4's firmware was built with a 500 ms failsafe instead of 100 ms.
# Format: see sim_robot/scenario.py; the wiring keys: sim_robot/wiring.py.
name: slow_failsafe
description: "Robot 4's firmware was built with a 500 ms failsafe instead of 100 ms."
seed: 1
duration: null
tick_ms: 10
pose: true
robots:
  - {id: 1, pose: [0.0, 0.75, 0.0]}
  - {id: 2, pose: [0.0, 0.25, 0.0]}
  - {id: 3, pose: [0.0, -0.25, 0.0]}
  - {id: 4, pose: [0.0, -0.75, 0.0], firmware: {failsafe_ms: 500}}
