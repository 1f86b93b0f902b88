# A healthy team behind a bad radio: 2 % independent attempt loss plus Gilbert-Elliott
# bursts that cover 20 % of the time and last 50 ms on average (every attempt inside a
# burst fails).  Long-run attempt failure rate: 0.8 * 0.02 + 0.2 * 1.0 = 21.6 %.
name: lossy_link
description: Healthy robots; 2 % random loss plus 50 ms bursts covering 20 % of the time.
seed: 1
duration: 60.0
tick_ms: 10
pose: true
defaults:
  link:
    loss: 0.02
    burst: {fraction: 0.2, mean_ms: 50, loss: 1.0}
    retries: 3
    retry_delay: 1
    data_rate: 2mbps
robots:                      # ids are protocol addresses; paper robot i = address i
  - {id: 1, pose: [0.0, 0.75, 0.0]}
  - {id: 2, pose: [0.0, 0.25, 0.0]}
  - {id: 3, pose: [0.0, -0.25, 0.0]}
  - {id: 4, pose: [0.0, -0.75, 0.0]}
