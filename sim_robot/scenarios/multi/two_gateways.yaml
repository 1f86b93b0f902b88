# The paper's four robots on two gateways (sim_robot/multi.py): robots 1, 2 on gateway 0, robots
# 3, 4 on gateway 1 as its radio ids 1, 2 (team ids and radio ids differ there on purpose).
# Open with sim://two_gateways?gateway=0 and ...?gateway=1; the lab file's gateways: says the same.
name: two_gateways
description: Four healthy robots line abreast 0.5 m apart on two gateways, a clean link.
seed: 1
duration: 20.0
tick_ms: 10
pose: true
gateways:
  - channel: 76
    robots:
      - {id: 1, radio_id: 1, pose: [0.0, 0.75, 0.0]}
      - {id: 2, radio_id: 2, pose: [0.0, 0.25, 0.0]}
  - channel: 90
    robots:
      - {id: 3, radio_id: 1, pose: [0.0, -0.25, 0.0]}
      - {id: 4, radio_id: 2, pose: [0.0, -0.75, 0.0]}
