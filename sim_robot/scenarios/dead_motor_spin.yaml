# A dead motor spinning a robot into its neighbour (issue 17): four robots abreast, 0.3 m apart.
# Robot 2's right motor dies at t = 10 s; its left wheel still drives, so it pivots about its
# right wheel and swings its body towards robot 3 (on its right) until the fault is isolated and
# confirmed severe and robot 2 is stopped.  The safety filter keeps robot 3 (and robot 2 itself,
# once it knows its right wheel is gone) at d_min or more.
name: dead_motor_spin
description: Four abreast 0.3 m apart; robot 2's right motor dies at t = 10 s and it pivots towards robot 3.
seed: 3
duration: 30.0
tick_ms: 10
pose: true
robots:
  - {id: 1, pose: [0.0, 0.45, 0.0]}
  - {id: 2, pose: [0.0, 0.15, 0.0]}
  - {id: 3, pose: [0.0, -0.15, 0.0]}
  - {id: 4, pose: [0.0, -0.45, 0.0]}
faults:
  - {robot: 2, wheel: right, kind: dead, at: 10.0}
controller:
  trajectory: {kind: line, speed: 0.15}
  formation:
    plans:
      - [[0.0, 0.0]]
      - [[0.0, 0.15], [0.0, -0.15]]
      - [[0.0, 0.3], [0.0, 0.0], [0.0, -0.3]]
      - [[0.0, 0.45], [0.0, 0.15], [0.0, -0.15], [0.0, -0.45]]
