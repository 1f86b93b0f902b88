# Two formations crossing (issue 17): robots 1-4 in a column on the left of the team path
# (y = 0.9 m, 0.6 m apart along x), robots 5-8 in a column on its right (y = -0.9 m, staggered by
# 0.15 m), and the formation puts each column on the other side: the two columns cross each
# other like a zip while the team moves along +x.  Driving straight across, each robot would pass
# 0.15 m from one of the other column (closer than the robots' radius sum); the safety filter makes
# them pass through the gaps instead, at least d_min from everyone.
name: formations_crossing
description: Two staggered columns of four swap sides of the path, crossing each other.
seed: 11
duration: 30.0
tick_ms: 10
pose: true
robots:
  - {id: 1, pose: [1.35, 0.9, 0.0]}
  - {id: 2, pose: [0.75, 0.9, 0.0]}
  - {id: 3, pose: [0.15, 0.9, 0.0]}
  - {id: 4, pose: [-0.45, 0.9, 0.0]}
  - {id: 5, pose: [1.2, -0.9, 0.0]}
  - {id: 6, pose: [0.6, -0.9, 0.0]}
  - {id: 7, pose: [0.0, -0.9, 0.0]}
  - {id: 8, pose: [-0.6, -0.9, 0.0]}
controller:
  safety: {enabled: true}   # the collision-avoidance filter (opt-in; docs/safety.md)
  trajectory: {kind: line, speed: 0.1}
  formation:
    plans:   # plans[n-1] for n members (robots in id order); the crossing is the 8-robot plan
      - [[0.0, 0.0]]
      - [[0.0, 0.3], [0.0, -0.3]]
      - [[0.0, 0.6], [0.0, 0.0], [0.0, -0.6]]
      - [[0.0, 0.9], [0.0, 0.3], [0.0, -0.3], [0.0, -0.9]]
      - [[0.0, 1.2], [0.0, 0.6], [0.0, 0.0], [0.0, -0.6], [0.0, -1.2]]
      - [[0.0, 1.5], [0.0, 0.9], [0.0, 0.3], [0.0, -0.3], [0.0, -0.9], [0.0, -1.5]]
      - [[0.0, 1.8], [0.0, 1.2], [0.0, 0.6], [0.0, 0.0], [0.0, -0.6], [0.0, -1.2], [0.0, -1.8]]
      - [[1.35, -0.9], [0.75, -0.9], [0.15, -0.9], [-0.45, -0.9], [1.2, 0.9], [0.6, 0.9], [0.0, 0.9], [-0.6, 0.9]]
