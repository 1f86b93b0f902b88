# Four healthy robots on a clean radio link: the reference run.
# Format: see sim_robot/scenario.py.
name: fault_free
description: Four healthy robots, line abreast 0.5 m apart, a clean link.
seed: 1
duration: 60.0
tick_ms: 10
pose: true
robots:                      # ids are protocol addresses; paper robot i = address i
  - {id: 1, pose: [0.0, 0.75, 0.0]}
  - {id: 2, pose: [0.0, 0.25, 0.0]}
  - {id: 3, pose: [0.0, -0.25, 0.0]}
  - {id: 4, pose: [0.0, -0.75, 0.0]}
