# A dead motor spinning a robot into its neighbour (issue 17): four robots abreast, 0.28 m apart,
# in a slow convoy (0.05 m/s).
# At t = 10 s robot 2's right motor dies and its left motor's driver sticks at 90 % duty: the
# estimator isolates the dead right wheel, the fault is severe and robot 2 is excluded and its
# motors commanded off, but the stuck left motor keeps driving, so robot 2 spins about its right
# wheel for the rest of the mission, its centre swinging up to 0.14 m towards robot 3 on its right.  Robot
# 2 no longer cooperates: robot 3's safety filter takes the whole constraint against a moving
# obstacle whose velocity it knows only from the team's state board.
name: dead_motor_spin
description: Four abreast 0.28 m apart; robot 2's right motor dies and its left sticks at 90 % at t = 10 s.
seed: 3
duration: 30.0
tick_ms: 10
pose: true
robots:
  - {id: 1, pose: [0.0, 0.42, 0.0]}
  - {id: 2, pose: [0.0, 0.14, 0.0]}
  - {id: 3, pose: [0.0, -0.14, 0.0]}
  - {id: 4, pose: [0.0, -0.42, 0.0]}
faults:
  - {robot: 2, wheel: right, kind: dead, at: 10.0}
  - {robot: 2, wheel: left, kind: stuck, duty: 0.9, at: 10.0}
controller:
  safety: {enabled: true}   # the collision-avoidance filter (opt-in; docs/safety.md)
  trajectory: {kind: line, speed: 0.05}
  formation:
    plans:
      - [[0.0, 0.0]]
      - [[0.0, 0.14], [0.0, -0.14]]
      - [[0.0, 0.28], [0.0, 0.0], [0.0, -0.28]]
      - [[0.0, 0.42], [0.0, 0.14], [0.0, -0.14], [0.0, -0.42]]
