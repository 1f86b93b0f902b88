"""The lab configuration's ``checks:`` section: thresholds of ``daftc check`` and what ``daftc run``
checks before it arms (host/check/__init__.py says what each check does and why these defaults).

    checks:
      before_run: [answers, versions, battery, imu]   # daftc run's quick subset
      build_id: ""               # the gateway firmware build it must report (8 hex digits); "": any
      min_link_quality: 0.9      # acknowledged / sent radio exchanges over the rest window
      max_rtt_ms: 50.0           # COMMAND sent -> TELEMETRY naming it received, p90
      min_battery_v: 5.5         # the reference robot's 6 V pack (4 NiMH cells) at ~1.4 V/cell
      max_gyro_bias: 0.05        # rad/s (2.9 deg/s) on any axis at rest
      gravity_axis: "+z"         # the IMU axis that points up when the robot stands level
      max_tilt_deg: 10.0         # gravity within this angle of gravity_axis
      spin_duty: 0.3             # the wheel spin's duty (fraction of the supply)
      spin_s: 0.4                # each wheel spins this long
      min_spin_ticks: 20         # encoder counts a spin must move (ticks_per_rev 1440: 5 degrees)
      min_spin_rate: 0.1         # rad/s of mean yaw rate a spin must show on the gyro
      max_failsafe_ms: 200.0     # last new command -> TELEMETRY showing failsafe latched
"""

from __future__ import annotations

from dataclasses import dataclass

from host.estimation.config_dict import ConfigBase, require

#: every check family, in the order daftc check runs and prints them
FAMILIES = ("answers", "versions", "battery", "imu", "wheels", "failsafe")
#: the families that move no wheel (daftc run's default before_run)
QUICK = ("answers", "versions", "battery", "imu")
AXES = ("+x", "-x", "+y", "-y", "+z", "-z")


@dataclass(frozen=True)
class CheckConfig(ConfigBase):
    before_run: tuple[str, ...] = QUICK  # what daftc run checks before it arms; []: nothing
    build_id: str = ""  # 8 hex digits every node's firmware must report; "": any, but the same
    min_link_quality: float = 0.9  # acked / sent radio exchanges over the rest window
    max_rtt_ms: float = 50.0  # COMMAND sent -> the TELEMETRY naming it, 90th percentile
    min_battery_v: float = 5.5  # V
    max_gyro_bias: float = 0.05  # rad/s, any axis, at rest
    gravity_axis: str = "+z"  # the IMU axis pointing up on a level floor
    max_tilt_deg: float = 10.0
    spin_duty: float = 0.3  # fraction of the supply
    spin_s: float = 0.4  # s per wheel
    min_spin_ticks: int = 20  # encoder counts a spin must move
    min_spin_rate: float = 0.1  # rad/s mean yaw rate a spin must show
    max_failsafe_ms: float = 200.0  # last new command -> TELEMETRY with failsafe latched

    def __post_init__(self) -> None:
        for k, fam in enumerate(self.before_run):
            require(fam in FAMILIES, f"checks.before_run[{k}]",
                    f"{fam!r} is not a check: use {', '.join(FAMILIES)}")
        require(len(set(self.before_run)) == len(self.before_run), "checks.before_run", "names a check twice")
        bid = self.build_id
        require(bid == "" or (len(bid) == 8 and all(c in "0123456789abcdefABCDEF" for c in bid)),
                "checks.build_id", f"must be 8 hex digits (READY.build_id), or empty for any; got {bid!r}")
        require(0.0 <= self.min_link_quality <= 1.0, "checks.min_link_quality", "must lie in [0, 1]")
        require(0.0 < self.max_rtt_ms <= 10_000, "checks.max_rtt_ms", "must lie in (0, 10000]")
        require(0.0 <= self.min_battery_v <= 12.75, "checks.min_battery_v",
                "must lie in [0, 12.75] V (TELEMETRY.battery's range)")
        require(0.0 < self.max_gyro_bias <= 4.0, "checks.max_gyro_bias", "must lie in (0, 4] rad/s")
        require(self.gravity_axis in AXES, "checks.gravity_axis", f"must be one of {', '.join(AXES)}")
        require(0.0 < self.max_tilt_deg < 90.0, "checks.max_tilt_deg", "must lie in (0, 90) degrees")
        require(0.02 <= self.spin_duty <= 1.0, "checks.spin_duty", "must lie in [0.02, 1]")
        require(0.05 <= self.spin_s <= 5.0, "checks.spin_s", "must lie in [0.05, 5] s")
        require(1 <= self.min_spin_ticks <= 100_000, "checks.min_spin_ticks", "must lie in 1..100000")
        require(0.0 < self.min_spin_rate <= 10.0, "checks.min_spin_rate", "must lie in (0, 10] rad/s")
        require(0.0 < self.max_failsafe_ms <= 10_000, "checks.max_failsafe_ms", "must lie in (0, 10000]")

    @property
    def expected_build(self) -> int | None:
        return int(self.build_id, 16) if self.build_id else None
