# An excluded robot stopped in the re-forming team's path (issue 17): four robots in a column
# along +x (robot 1 leads, 0.5 m apart).  Robot 1's left motor loses 90 % at t = 8 s: the fault is
# severe, robot 1 is excluded and stops where it is, and the three others re-form the column with
# robot 2 in the lead slot, so every one of them drives through the spot where robot 1 stands.
# The safety filter (controller.safety) makes them pass round it; with it off they run into it.
name: excluded_in_path
description: Column of four; robot 1 (the leader) excluded at t = 8 s and stopped in the others' path.
seed: 7
duration: 30.0
tick_ms: 10
pose: true
robots:
  - {id: 1, pose: [1.5, 0.0, 0.0]}
  - {id: 2, pose: [1.0, 0.0, 0.0]}
  - {id: 3, pose: [0.5, 0.0, 0.0]}
  - {id: 4, pose: [0.0, 0.0, 0.0]}
faults:
  - {robot: 1, wheel: left, kind: loce, loce: 0.9, at: 8.0}
controller:
  safety: {enabled: true}   # the collision-avoidance filter (opt-in; docs/safety.md)
  trajectory: {kind: line, speed: 0.15}
  formation:
    plans:
      - [[1.5, 0.0]]
      - [[1.5, 0.0], [1.0, 0.0]]
      - [[1.5, 0.0], [1.0, 0.0], [0.5, 0.0]]
      - [[1.5, 0.0], [1.0, 0.0], [0.5, 0.0], [0.0, 0.0]]
