# Bring-up check scenario (daftc check, tests/check): Robot 2's gyro has a 0.1 rad/s (5.7 deg/s) yaw-rate bias at rest.
# Format: see sim_robot/scenario.py; the wiring keys: sim_robot/wiring.py.
name: gyro_bias
description: "Robot 2's gyro has a 0.1 rad/s (5.7 deg/s) yaw-rate bias at rest."
seed: 1
duration: null
tick_ms: 10
pose: true
robots:
  - {id: 1, pose: [0.0, 0.75, 0.0]}
  - {id: 2, pose: [0.0, 0.25, 0.0], sensors: {imu: {gyro_bias: [0.0, 0.0, 0.1]}}}
  - {id: 3, pose: [0.0, -0.25, 0.0]}
  - {id: 4, pose: [0.0, -0.75, 0.0]}
