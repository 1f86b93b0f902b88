# Two formations crossing (issue 17): robots 1-4 start abreast on the left of the team path
# (y = 1.3 .. 0.4 m), robots 5-8 on its right (y = -0.4 .. -1.3 m), and the formation puts each
# group on the other side, so the two lines of four drive through each other while the team moves
# along +x.  The safety filter keeps every pair at least d_min apart while they pass.
name: formations_crossing
description: Two lines of four swap sides of the path, passing through each other.
seed: 11
duration: 30.0
tick_ms: 10
pose: true
robots:
  - {id: 1, pose: [0.0, 1.3, 0.0]}
  - {id: 2, pose: [0.0, 1.0, 0.0]}
  - {id: 3, pose: [0.0, 0.7, 0.0]}
  - {id: 4, pose: [0.0, 0.4, 0.0]}
  - {id: 5, pose: [0.0, -0.4, 0.0]}
  - {id: 6, pose: [0.0, -0.7, 0.0]}
  - {id: 7, pose: [0.0, -1.0, 0.0]}
  - {id: 8, pose: [0.0, -1.3, 0.0]}
controller:
  trajectory: {kind: line, speed: 0.1}
  formation:
    plans:   # plans[n-1] for n members; the crossing is the 8-robot plan (robots in id order)
      - [[0.0, 0.0]]
      - [[0.0, 0.2], [0.0, -0.2]]
      - [[0.0, 0.4], [0.0, 0.0], [0.0, -0.4]]
      - [[0.0, 0.6], [0.0, 0.2], [0.0, -0.2], [0.0, -0.6]]
      - [[0.0, 0.8], [0.0, 0.4], [0.0, 0.0], [0.0, -0.4], [0.0, -0.8]]
      - [[0.0, 1.0], [0.0, 0.6], [0.0, 0.2], [0.0, -0.2], [0.0, -0.6], [0.0, -1.0]]
      - [[0.0, 1.2], [0.0, 0.8], [0.0, 0.4], [0.0, 0.0], [0.0, -0.4], [0.0, -0.8], [0.0, -1.2]]
      - [[0.0, -0.4], [0.0, -0.7], [0.0, -1.0], [0.0, -1.3], [0.0, 1.3], [0.0, 1.0], [0.0, 0.7], [0.0, 0.4]]
