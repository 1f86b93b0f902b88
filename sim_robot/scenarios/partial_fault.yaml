# The paper's partial-fault case: 40 % loss of control effectiveness on robot 2's
# right motor at t = 20 s (theta_R = 0.6, a partial fault: 0 < zeta <= 0.65).
name: partial_fault
description: Robot 2, right motor, 40 % LOCE (abrupt) at t = 20 s.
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
  - {robot: 2, wheel: right, kind: loce, loce: 0.4, at: 20.0}
