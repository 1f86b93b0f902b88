# The paper's four-robot team, for the lab (daftc run --config configs/lab4.yaml).
# Every key is optional except `robots`; the values below are the defaults unless marked.
# Check a change with:  daftc config check configs/lab4.yaml

robots: [1, 2, 3, 4]            # team addresses; robot i of the paper is address i

gateway:
  port: /dev/ttyUSB0            # the gateway's USB serial port (daftc run --port overrides it)
  baudrate: 1000000             # the gateway firmware's rate, exact at 16 MHz (firmware/README.md)
  handshake_timeout_s: 5.0      # how long to wait for READY (an Arduino resets when the port opens)
  radio:
    channel: 76                 # 2476 MHz
    data_rate: 2mbps            # 250kbps, 1mbps or 2mbps
    retries: 3                  # auto-retransmits per exchange
    retry_delay: 1              # (n + 1) * 250 us between retransmits
    address_base: daft          # robot i listens on "daft" + byte i (the robot firmware's default:
                                # channel, rate and base are fixed when the robot is built)
    # addresses: {2: "e7e7e7e7e7"}   # explicit 5-byte addresses, hex, where a robot differs

loop:
  period_s: 0.01                # 100 Hz, as in the paper
  command_expiry_ms: 100        # a robot stops when it has no newer command for this long
  duration_s: 60.0              # mission length
  realtime:                     # wall-clock runs only (daftc run); lockstep runs ignore it
    priority: 50                # SCHED_FIFO priority 1..99 (0: normal); needs root, CAP_SYS_NICE or an rtprio limit
    cpus: []                    # pin the loop to these CPUs, e.g. [2]; []: any
    lock_memory: true           # mlockall, when locked memory is unlimited (root or memlock unlimited)
    required: false             # false: warn and run on when a setting is refused; true: refuse to start

odometry:
  ticks_per_rev: 1440           # encoder counts per wheel revolution
  use_pose: true                # use POSE messages from a localisation source when they arrive
  max_pose_age_s: 0.05
  gyro_weight: 0.0              # 0: heading from the encoders only; 1: from the gyro only

log:
  flush_every_s: 1.0            # a crash loses at most this much of the run log

controller:
  robot:                        # MODEL.md §2 [guess] values: measure your robots
    r: 0.033
    L: 0.07
  # The team reference starts at (0, 0) heading +x.  Place the robots on their slots before the
  # start: abreast, 0.5 m apart, robot 1 at y = +0.75 ... robot 4 at y = -0.75, all facing +x
  # (as the emulator's scenarios do).  A robot far from its slot saturates its motors while it
  # converges, and the estimator may flag that transient.
  trajectory:
    kind: line                  # line, circle or waypoints
    speed: 0.15                 # m/s: 9 m in 60 s; shorten loop.duration_s for a small lab
    heading: 0.0
  formation:                    # plans[n-1]: the slots (forward, left) in m for n robots
    plans:
      - [[0.0, 0.0]]
      - [[0.0, 0.25], [0.0, -0.25]]
      - [[0.0, 0.5], [0.0, 0.0], [0.0, -0.5]]                        # after one exclusion
      - [[0.0, 0.75], [0.0, 0.25], [0.0, -0.25], [0.0, -0.75]]       # the four robots abreast
  estimator:
    ekf:
      # every sensor, each fused at the time it was sampled (docs/estimator.md): the pose from
      # POSE when the lab sends it, the encoders' wheel speeds and the gyro's yaw rate (its bias
      # is estimated).  The paper's pose-only bank: measure_wheel_speeds: false, measure_gyro: false
      measure_pose: true
      measure_wheel_speeds: true
      measure_gyro: true
      wheel_speed_average: true   # encoder counts over the robot's sample interval: a mean speed
      r_xy: 2.5e-5                # (5 mm)^2 localisation; starting values when noise.mode is adaptive
      r_phi: 1.0e-4               # (10 mrad)^2
      r_wheel: 0.04               # (0.2 rad/s)^2: 1440-count encoders over 10 ms quantise to 0.44 rad/s
      r_gyro: 1.0e-6              # (1 mrad/s)^2 gyro and motor-model yaw-rate disagreement
    fusion:
      horizon_ticks: 2            # the banks run 20 ms behind now (TELEMETRY rides in the next ACK);
      # a sample older than that on arrival is counted and dropped.  A camera whose POSE arrives
      # 50 ms late: horizon_ticks: 6 to fuse it (else it is dropped and the encoders and gyro diagnose)
      pose_delay_s: 0.0           # the localisation's capture-to-stamp latency (POSE stamps cannot show it)
    noise:
      mode: adaptive              # R learnt from the innovations (start-up window, then
      # covariance matching within bounds); fixed: the ekf values above for the whole run
      r_min_scale: 1.0            # the ekf values are floors: R is only ever raised to what the data show
      # (a lower R from a quiet stretch would turn the next manoeuvre's model error into an alarm)
    hypothesis:
      probability_floor: 0.001
      isolate_samples: 5
    severity:
      dead_band: 0.1            # ζ below this counts as healthy
      severe_threshold: 0.65    # the paper's partial/severe boundary
  smc: {C: 1.0, lam: 5.0, beta: 2.0, K: 20.0, phi: 0.5, tau_limit: 0.15}
  graph:
    edges: [[1, 2, 1.0], [2, 3, 1.0], [3, 4, 1.0], [4, 1, 1.0]]   # the ring; weights a_ij
