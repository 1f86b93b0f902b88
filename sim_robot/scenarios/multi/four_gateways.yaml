# 64 robots on 4 gateways of 16 (sim_robot/multi.py): team ids 1..64, gateway g serves robots
# 16g+1..16g+16 as radio ids 0..15 on channel 70+5g.  The robots start on the host's default
# formation for 64 (a regular polygon, no formation.plans) of radius 4.2798 m, slot k = robot k+1,
# facing +x.  Open with sim://four_gateways?gateway=0 .. ?gateway=3.
name: four_gateways
description: 64 healthy robots on a polygon, 4 gateways x 16, a clean link.
seed: 1
duration: 20.0
tick_ms: 10
pose: true
gateways:
  - channel: 70
    robots:
      - {id: 1, radio_id: 0, pose: [4.2798, 0.0000, 0.0]}
      - {id: 2, radio_id: 1, pose: [4.2592, 0.4195, 0.0]}
      - {id: 3, radio_id: 2, pose: [4.1976, 0.8349, 0.0]}
      - {id: 4, radio_id: 3, pose: [4.0955, 1.2424, 0.0]}
      - {id: 5, radio_id: 4, pose: [3.9540, 1.6378, 0.0]}
      - {id: 6, radio_id: 5, pose: [3.7744, 2.0175, 0.0]}
      - {id: 7, radio_id: 6, pose: [3.5585, 2.3777, 0.0]}
      - {id: 8, radio_id: 7, pose: [3.3083, 2.7151, 0.0]}
      - {id: 9, radio_id: 8, pose: [3.0263, 3.0263, 0.0]}
      - {id: 10, radio_id: 9, pose: [2.7151, 3.3083, 0.0]}
      - {id: 11, radio_id: 10, pose: [2.3777, 3.5585, 0.0]}
      - {id: 12, radio_id: 11, pose: [2.0175, 3.7744, 0.0]}
      - {id: 13, radio_id: 12, pose: [1.6378, 3.9540, 0.0]}
      - {id: 14, radio_id: 13, pose: [1.2424, 4.0955, 0.0]}
      - {id: 15, radio_id: 14, pose: [0.8349, 4.1976, 0.0]}
      - {id: 16, radio_id: 15, pose: [0.4195, 4.2592, 0.0]}
  - channel: 75
    robots:
      - {id: 17, radio_id: 0, pose: [0.0000, 4.2798, 0.0]}
      - {id: 18, radio_id: 1, pose: [-0.4195, 4.2592, 0.0]}
      - {id: 19, radio_id: 2, pose: [-0.8349, 4.1976, 0.0]}
      - {id: 20, radio_id: 3, pose: [-1.2424, 4.0955, 0.0]}
      - {id: 21, radio_id: 4, pose: [-1.6378, 3.9540, 0.0]}
      - {id: 22, radio_id: 5, pose: [-2.0175, 3.7744, 0.0]}
      - {id: 23, radio_id: 6, pose: [-2.3777, 3.5585, 0.0]}
      - {id: 24, radio_id: 7, pose: [-2.7151, 3.3083, 0.0]}
      - {id: 25, radio_id: 8, pose: [-3.0263, 3.0263, 0.0]}
      - {id: 26, radio_id: 9, pose: [-3.3083, 2.7151, 0.0]}
      - {id: 27, radio_id: 10, pose: [-3.5585, 2.3777, 0.0]}
      - {id: 28, radio_id: 11, pose: [-3.7744, 2.0175, 0.0]}
      - {id: 29, radio_id: 12, pose: [-3.9540, 1.6378, 0.0]}
      - {id: 30, radio_id: 13, pose: [-4.0955, 1.2424, 0.0]}
      - {id: 31, radio_id: 14, pose: [-4.1976, 0.8349, 0.0]}
      - {id: 32, radio_id: 15, pose: [-4.2592, 0.4195, 0.0]}
  - channel: 80
    robots:
      - {id: 33, radio_id: 0, pose: [-4.2798, 0.0000, 0.0]}
      - {id: 34, radio_id: 1, pose: [-4.2592, -0.4195, 0.0]}
      - {id: 35, radio_id: 2, pose: [-4.1976, -0.8349, 0.0]}
      - {id: 36, radio_id: 3, pose: [-4.0955, -1.2424, 0.0]}
      - {id: 37, radio_id: 4, pose: [-3.9540, -1.6378, 0.0]}
      - {id: 38, radio_id: 5, pose: [-3.7744, -2.0175, 0.0]}
      - {id: 39, radio_id: 6, pose: [-3.5585, -2.3777, 0.0]}
      - {id: 40, radio_id: 7, pose: [-3.3083, -2.7151, 0.0]}
      - {id: 41, radio_id: 8, pose: [-3.0263, -3.0263, 0.0]}
      - {id: 42, radio_id: 9, pose: [-2.7151, -3.3083, 0.0]}
      - {id: 43, radio_id: 10, pose: [-2.3777, -3.5585, 0.0]}
      - {id: 44, radio_id: 11, pose: [-2.0175, -3.7744, 0.0]}
      - {id: 45, radio_id: 12, pose: [-1.6378, -3.9540, 0.0]}
      - {id: 46, radio_id: 13, pose: [-1.2424, -4.0955, 0.0]}
      - {id: 47, radio_id: 14, pose: [-0.8349, -4.1976, 0.0]}
      - {id: 48, radio_id: 15, pose: [-0.4195, -4.2592, 0.0]}
  - channel: 85
    robots:
      - {id: 49, radio_id: 0, pose: [-0.0000, -4.2798, 0.0]}
      - {id: 50, radio_id: 1, pose: [0.4195, -4.2592, 0.0]}
      - {id: 51, radio_id: 2, pose: [0.8349, -4.1976, 0.0]}
      - {id: 52, radio_id: 3, pose: [1.2424, -4.0955, 0.0]}
      - {id: 53, radio_id: 4, pose: [1.6378, -3.9540, 0.0]}
      - {id: 54, radio_id: 5, pose: [2.0175, -3.7744, 0.0]}
      - {id: 55, radio_id: 6, pose: [2.3777, -3.5585, 0.0]}
      - {id: 56, radio_id: 7, pose: [2.7151, -3.3083, 0.0]}
      - {id: 57, radio_id: 8, pose: [3.0263, -3.0263, 0.0]}
      - {id: 58, radio_id: 9, pose: [3.3083, -2.7151, 0.0]}
      - {id: 59, radio_id: 10, pose: [3.5585, -2.3777, 0.0]}
      - {id: 60, radio_id: 11, pose: [3.7744, -2.0175, 0.0]}
      - {id: 61, radio_id: 12, pose: [3.9540, -1.6378, 0.0]}
      - {id: 62, radio_id: 13, pose: [4.0955, -1.2424, 0.0]}
      - {id: 63, radio_id: 14, pose: [4.1976, -0.8349, 0.0]}
      - {id: 64, radio_id: 15, pose: [4.2592, -0.4195, 0.0]}
