# A partial fault during a turn (issue 17): four robots abreast, 0.36 m apart, on a circle of
# radius 1.5 m (turning left).  Robot 2's right motor loses 50 % at t = 12 s, in the middle of the
# turn: it falls back until the team slows to its pace, while its neighbours still close in.
name: partial_fault_turn
description: Four abreast 0.36 m apart on a 1.5 m circle; robot 2, right motor, 50 % LOCE at t = 12 s.
seed: 5
duration: 30.0
tick_ms: 10
pose: true
robots:
  - {id: 1, pose: [0.0, 0.54, 0.0]}
  - {id: 2, pose: [0.0, 0.18, 0.0]}
  - {id: 3, pose: [0.0, -0.18, 0.0]}
  - {id: 4, pose: [0.0, -0.54, 0.0]}
faults:
  - {robot: 2, wheel: right, kind: loce, loce: 0.5, at: 12.0}
controller:
  safety: {enabled: true}   # the collision-avoidance filter (opt-in; docs/safety.md)
  trajectory: {kind: circle, speed: 0.15, radius: 1.5, x0: 0.0, y0: 1.5}
  formation:
    plans:
      - [[0.0, 0.0]]
      - [[0.0, 0.18], [0.0, -0.18]]
      - [[0.0, 0.36], [0.0, 0.0], [0.0, -0.36]]
      - [[0.0, 0.54], [0.0, 0.18], [0.0, -0.18], [0.0, -0.54]]
