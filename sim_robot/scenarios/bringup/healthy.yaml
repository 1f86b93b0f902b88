# Bring-up check scenario (daftc check, tests/check): Four healthy robots as built: daftc check passes every check.
# Format: see sim_robot/scenario.py; the wiring keys: sim_robot/wiring.py.
name: healthy
description: "Four healthy robots as built: daftc check passes every check."
seed: 1
duration: null
tick_ms: 10
pose: true
robots:
  - {id: 1, pose: [0.0, 0.75, 0.0]}
  - {id: 2, pose: [0.0, 0.25, 0.0]}
  - {id: 3, pose: [0.0, -0.25, 0.0]}
  - {id: 4, pose: [0.0, -0.75, 0.0]}
