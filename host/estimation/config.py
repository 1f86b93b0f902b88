"""Configuration of the fault estimator (docs/model.md §4-6); every default is docs/model.md's value.

Values marked [guess] in docs/model.md are here so that a real robot can override them from YAML
(``EstimatorConfig.from_dict(mapping)``); nothing in the estimator hard-codes them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from host.estimation.config_dict import ConfigBase, require


@dataclass(frozen=True)
class EkfConfig(ConfigBase):
    """Noise settings of each EKF of the bank [guess, docs/model.md §4].

    Process noises are variances per ``nominal_dt`` step and scale linearly with the actual dt,
    so a tick of a different length (or a gap) gets the matching amount of noise.
    """

    r_xy: float = 0.005**2  # measurement variance of x and y, m^2
    r_phi: float = 0.01**2  # measurement variance of the heading, rad^2
    q_pose: float = 1e-7  # process variance of x, y (m^2) and phi (rad^2) per nominal step
    q_theta: float = 1e-5  # random-walk variance of theta per nominal step
    p0_pose_scale: float = 1.0  # initial pose covariance = scale * R (initialised from a measurement)
    p0_theta: float = 1e-2  # initial variance of theta
    nominal_dt: float = 0.01  # s, the step the q_* values refer to
    theta_min: float = 0.0  # θ̂ of a fault filter is projected onto [theta_min, theta_max] after each
    theta_max: float = 1.02  # update: a LOCE cannot make a wheel faster, so a fault filter may not
    # explain the other wheel's fault by θ > 1 (which would isolate the wrong side in pose-only mode)
    measure_wheel_speeds: bool = True  # docs/model.md §10 "beyond the paper": y = pose + (ω_R, ω_L);
    # False is the paper's pose-only variant
    r_wheel: float = 0.1**2  # variance of a measured wheel speed, encoder noise plus the healthy-motor
    # model's error (rad/s)^2 [guess]
    wheel_speed_average: bool = False  # True when ω comes from encoder counts over the tick (the mean
    # speed over the interval); False when it is the speed at the sample instant

    def __post_init__(self) -> None:
        for name in ("r_xy", "r_phi", "q_pose", "q_theta", "p0_pose_scale", "p0_theta", "nominal_dt",
                     "r_wheel"):
            require(getattr(self, name) > 0, f"ekf.{name}", "must be > 0")
        require(0.0 <= self.theta_min < 1.0 < self.theta_max, "ekf.theta_min/theta_max",
                "need 0 <= theta_min < 1 < theta_max")


@dataclass(frozen=True)
class HypothesisConfig(ConfigBase):
    """Recursive Bayesian hypothesis test (docs/model.md §5)."""

    probability_floor: float = 1e-3  # each σ_j is kept >= this (docs/model.md §5: 1e-3 … 5e-2)
    detect_probability: float = 0.9  # detection when 1 − σ_0 >= this ...
    detect_samples: int = 3  # ... for this many consecutive measured samples
    isolate_probability: float = 0.9  # isolation when σ_m >= this and σ_m is the larger fault hypothesis ...
    isolate_samples: int = 5  # ... for this many consecutive measured samples
    recover_samples: int = 100  # an isolated fault is cleared after this many samples without detection

    def __post_init__(self) -> None:
        require(0 < self.probability_floor < 1 / 3, "hypothesis.probability_floor", "must lie in (0, 1/3)")
        require(0.5 <= self.detect_probability < 1, "hypothesis.detect_probability", "must lie in [0.5, 1)")
        require(0.5 <= self.isolate_probability < 1, "hypothesis.isolate_probability", "must lie in [0.5, 1)")
        for name in ("detect_samples", "isolate_samples", "recover_samples"):
            require(getattr(self, name) >= 1, f"hypothesis.{name}", "must be >= 1")


@dataclass(frozen=True)
class SeverityConfig(ConfigBase):
    """LOCE severity classes (docs/model.md §6; thresholds from the paper)."""

    dead_band: float = 0.1  # ζ below this counts as healthy (keeps noise from raising alarms)
    severe_threshold: float = 0.65  # ζ above this is severe, otherwise partial
    severe_samples: int = 20  # severe must hold this many consecutive measured samples to be confirmed

    def __post_init__(self) -> None:
        require(0 <= self.dead_band < self.severe_threshold <= 1, "severity",
                "need 0 <= dead_band < severe_threshold <= 1")
        require(self.severe_samples >= 1, "severity.severe_samples", "must be >= 1")


@dataclass(frozen=True)
class LinkConfig(ConfigBase):
    """Link awareness: how old a measurement may be before it counts as missing."""

    max_age: float = 0.015  # s; stale if its stamp is older than (now − latency) − max_age
    gap_history: int = 256  # how many of the latest tick numbers without a measurement are kept
    latency_ticks: int = 0  # how many ticks old a sample is on arrival (1 on the radio link: it rides
    # in the ACK payload); the EKF runs at the sample's time and is carried forward for control

    def __post_init__(self) -> None:
        require(self.max_age > 0, "link.max_age", "must be > 0")
        require(self.latency_ticks >= 0, "link.latency_ticks", "must be >= 0")
        require(self.gap_history >= 1, "link.gap_history", "must be >= 1")


@dataclass(frozen=True)
class EstimatorConfig(ConfigBase):
    """Everything the fault estimator needs."""

    ekf: EkfConfig = field(default_factory=EkfConfig)
    hypothesis: HypothesisConfig = field(default_factory=HypothesisConfig)
    severity: SeverityConfig = field(default_factory=SeverityConfig)
    link: LinkConfig = field(default_factory=LinkConfig)
    backend: str = "batched"  # "batched" (numpy over all robots) or "filterpy" (one object per filter)

    def __post_init__(self) -> None:
        require(self.backend in ("batched", "filterpy"), "estimator.backend",
                f"must be 'batched' or 'filterpy', got {self.backend!r}")
