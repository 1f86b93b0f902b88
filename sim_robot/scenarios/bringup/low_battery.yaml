# Bring-up check scenario (daftc check, tests/check): Robot 3's battery is flat: 5.2 V where the check wants 5.5 V.
# Format: see sim_robot/scenario.py; the wiring keys: sim_robot/wiring.py.
name: low_battery
description: "Robot 3's battery is flat: 5.2 V where the check wants 5.5 V."
seed: 1
duration: null
tick_ms: 10
pose: true
robots:
  - {id: 1, pose: [0.0, 0.75, 0.0]}
  - {id: 2, pose: [0.0, 0.25, 0.0]}
  - {id: 3, pose: [0.0, -0.25, 0.0], firmware: {battery_v: 5.2}}
  - {id: 4, pose: [0.0, -0.75, 0.0]}
