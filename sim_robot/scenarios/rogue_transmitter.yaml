# The paper's partial-fault case (robot 2, right motor, 40 % LOCE at t = 20 s) with an attacker
# on the lab's channel (issue 15, docs/security.md): from t = 2 s a rogue transmitter sends 50
# units a second -- forged, replayed, reordered beyond the window, bit-flipped -- at the four
# robots, and 20 forged/replayed/reordered/bit-flipped robot UPLINKs a second toward the host.  The robots are keyed (fresh random keys per run), so every rogue unit is rejected and
# counted, the mission completes, the real fault is detected and nothing else is.
name: rogue_transmitter
description: partial_fault (robot 2 right, 40 % LOCE at 20 s) under a 50 Hz rogue transmitter.
seed: 1
duration: 60.0
tick_ms: 10
pose: true
robots:
  - {id: 1, pose: [0.0, 0.75, 0.0]}
  - {id: 2, pose: [0.0, 0.25, 0.0]}
  - {id: 3, pose: [0.0, -0.25, 0.0]}
  - {id: 4, pose: [0.0, -0.75, 0.0]}
faults:
  - {robot: 2, wheel: right, kind: loce, loce: 0.4, at: 20.0}
auth: {keys: generate}
rogue_transmitter:
  rate_hz: 50
  kinds: [forged, replayed, reordered, bitflip]
  start_s: 2.0
  uplink_rate_hz: 20
