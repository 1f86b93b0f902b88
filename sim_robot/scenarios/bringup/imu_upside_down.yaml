# Bring-up check scenario (daftc check, tests/check): Robot 1's IMU board is mounted upside down (rolled 180 degrees).
# Format: see sim_robot/scenario.py; the wiring keys: sim_robot/wiring.py.
name: imu_upside_down
description: "Robot 1's IMU board is mounted upside down (rolled 180 degrees)."
seed: 1
duration: null
tick_ms: 10
pose: true
robots:
  - {id: 1, pose: [0.0, 0.75, 0.0], wiring: {imu_rotation_deg: [180.0, 0.0, 0.0]}}
  - {id: 2, pose: [0.0, 0.25, 0.0]}
  - {id: 3, pose: [0.0, -0.25, 0.0]}
  - {id: 4, pose: [0.0, -0.75, 0.0]}
