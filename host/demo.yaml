# The embedded default of `daftc demo`: the paper's four robots on the emulator.
# The scenarios (sim_robot/scenarios/*.yaml) start the robots abreast at y = 0.75, 0.25,
# -0.25, -0.75 m facing +x; the formation below puts them on those slots, and the team
# reference runs along +x at 0.15 m/s.  After a severe fault the three remaining robots
# re-form abreast at 0.5 m spacing.
robots: [1, 2, 3, 4]
gateway:
  port: sim://partial_fault
loop:
  period_s: 0.01
  command_expiry_ms: 100
  duration_s: 60.0
controller:
  estimator:
    ekf:
      # Pose-only (the paper's variant).  Wheel speeds from TELEMETRY are two radio exchanges
      # old (the ACK payload is loaded when the previous command arrives), so using them as a
      # same-time measurement raises false alarms during every acceleration.
      measure_wheel_speeds: false
  trajectory:
    kind: line
    speed: 0.15
  formation:
    plans:
      - [[0.0, 0.0]]
      - [[0.0, 0.25], [0.0, -0.25]]
      - [[0.0, 0.5], [0.0, 0.0], [0.0, -0.5]]
      - [[0.0, 0.75], [0.0, 0.25], [0.0, -0.25], [0.0, -0.75]]
