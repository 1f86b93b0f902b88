# The paper's severe-fault case: 70 % loss of control effectiveness on robot 2's
# left motor at t = 25 s (theta_L = 0.3, a severe fault: zeta > 0.65).
name: severe_fault
description: Robot 2, left motor, 70 % LOCE (abrupt) at t = 25 s.
seed: 1
duration: 60.0
tick_ms: 10
pose: true
robots:                      # ids are protocol addresses; paper robot i = address i
  - {id: 1, pose: [0.0, 0.75, 0.0]}
  - {id: 2, pose: [0.0, 0.25, 0.0]}
  - {id: 3, pose: [0.0, -0.25, 0.0]}
  - {id: 4, pose: [0.0, -0.75, 0.0]}
faults:
  - {robot: 2, wheel: left, kind: loce, loce: 0.7, at: 25.0}
