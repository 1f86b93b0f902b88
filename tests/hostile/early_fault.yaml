# partial_fault (sim_robot/scenarios/partial_fault.yaml) with the fault 16 s earlier, so that a
# hostile-line mission that must still find it is 8 s long instead of 22 s: robot 2 loses 40 %
# of its right motor's effectiveness (abrupt LOCE) at t = 4 s.
name: early_fault
description: Robot 2, right motor, 40 % LOCE (abrupt) at t = 4 s.
seed: 1
duration: 8.0
tick_ms: 10
pose: true
robots:
  - {id: 1, pose: [0.0, 0.75, 0.0]}
  - {id: 2, pose: [0.0, 0.25, 0.0]}
  - {id: 3, pose: [0.0, -0.25, 0.0]}
  - {id: 4, pose: [0.0, -0.75, 0.0]}
faults:
  - {robot: 2, wheel: right, kind: loce, loce: 0.4, at: 4.0}
