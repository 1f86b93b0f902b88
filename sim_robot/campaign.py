"""Randomised fault-diagnosis campaigns: one seed in, a list of mission scenarios out (pure).

:func:`generate_campaign` draws every mission of a campaign from one campaign seed, and
:func:`scenario_yaml` writes one as a scenario file (:mod:`sim_robot.scenario`) for the host to run
on ``sim://FILE``.  The team is the paper's four robots abreast (ids 1..4 at y = 0.75, 0.25, -0.25,
-0.75 m, the slots of host/demo.yaml's formation).  Nothing here runs a mission
(bench/fdi.py does).

Faulty missions (nominal sensors and a clean link unless ``perturb_faulty``): a random robot, wheel
and onset t₀ ~ U[5, 25] s, and one fault of a kind drawn from the mix :data:`FAULT_MIX`
(stratified: with n ≥ 4 missions every kind appears at least once and the rest follow the mix,
rounded by largest remainder; the order is shuffled):

``abrupt``  LOCE ζ ~ U[0.2, 0.9], a step at t₀;
``ramp``    incipient LOCE: ζ grows linearly from 0 at t₀ to ζ ~ U[0.2, 0.9] at t₀ + T, T ~ U[2, 8] s;
``dead``    θ = 0 from t₀ (ζ = 1);
``stuck``   the driver holds a duty ~ U[-1, 1] from t₀.

A faulty mission lasts until 10 s after the fault is complete (t₀ + T + 10 s, T = 0 unless ramped),
at most 40 s; a fault-free one :data:`FAULT_FREE_DURATION_S`.

Fault-free missions (and faulty ones with ``perturb_faulty``) perturb what the host cannot know:

* sensor noise × a factor ~ log-U[0.5, 4] (each sensor its own): the lab's localisation (POSE
  σ_xy, σ_φ: one factor for the team, one camera), each robot's IMU (accelerometer and gyro σ: one
  factor per robot), and the encoders (the emulator models them as quantisation only, so their
  factor divides ticks_per_rev: 1440 → 2880..360; one factor for the team, and the host's
  ``odometry.ticks_per_rev`` is set to match, since a lab knows its encoders);
* each robot's radio: mean attempt loss m ~ U[0, 0.2], of which a part b ~ U[0, m] comes from
  Gilbert-Elliott bursts (every attempt inside a burst fails; bursts last ~ U[10, 100] ms on
  average) and the rest is independent loss (m − b)/(1 − b) in the good state;
* arrival jitter on the gateway → host leg (:mod:`sim_robot.arrival`): a fraction ~ U[0.05, 0.5]
  of the frames arrives U(0, M] ms late, M ~ U[1, 20] ms.

Seeds: mission i's numbers come from ``SeedSequence(seed).spawn(n)[i]`` (faulty missions first),
so a campaign is a pure function of (seed, n_faulty, n_free, perturb_faulty); the scenario seed
of mission i (every random stream of the emulator) is drawn from that same stream.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import yaml

from sim_robot.errors import ParameterError

#: the team: (id, (x, y, phi)) as in sim_robot/scenarios/*.yaml and host/demo.yaml
TEAM: tuple[tuple[int, tuple[float, float, float]], ...] = (
    (1, (0.0, 0.75, 0.0)),
    (2, (0.0, 0.25, 0.0)),
    (3, (0.0, -0.25, 0.0)),
    (4, (0.0, -0.75, 0.0)),
)
#: share of each faulty kind in a campaign (stratified, see the module docstring)
FAULT_MIX: tuple[tuple[str, float], ...] = (("abrupt", 0.5), ("ramp", 0.2), ("dead", 0.15), ("stuck", 0.15))
FAULT_KINDS: tuple[str, ...] = tuple(k for k, _ in FAULT_MIX)
ONSET_RANGE_S = (5.0, 25.0)
ZETA_RANGE = (0.2, 0.9)
RAMP_RANGE_S = (2.0, 8.0)
STUCK_DUTY_RANGE = (-1.0, 1.0)
AFTER_FAULT_S = 10.0  # a faulty mission runs this long after its fault is complete ...
MAX_DURATION_S = 40.0  # ... but no longer than this
FAULT_FREE_DURATION_S = 30.0
NOISE_FACTOR_RANGE = (0.5, 4.0)  # × nominal, log-uniform
MAX_MEAN_LOSS = 0.2  # mean attempt loss of a link
BURST_MEAN_MS_RANGE = (10.0, 100.0)
JITTER_MAX_MS_RANGE = (1.0, 20.0)
JITTER_FRACTION_RANGE = (0.05, 0.5)
NOMINAL_TICKS_PER_REV = 1440
# nominal noise of the emulator's sensors (sim_robot.sensors defaults)
NOMINAL_POSE_XY = 0.005  # m
NOMINAL_POSE_HEADING = 0.01  # rad
NOMINAL_ACCEL = 0.026  # m/s²
NOMINAL_GYRO = 5.8e-4  # rad/s


@dataclass(frozen=True)
class FaultSpec:
    """The one fault of a faulty mission."""

    robot: int
    wheel: str  # right | left
    kind: str  # abrupt | ramp | dead | stuck (the campaign's kinds, not sim_robot.faults')
    onset_s: float
    zeta: float  # the final LOCE ζ (1 for dead, 0 for stuck: not a LOCE)
    ramp_s: float = 0.0  # > 0 only for ramp
    duty: float = 0.0  # the held duty, for stuck

    @property
    def complete_s(self) -> float:
        """When the fault reaches its final size (the onset, or the end of the ramp)."""
        return self.onset_s + self.ramp_s

    @property
    def is_loce(self) -> bool:
        return self.kind in ("abrupt", "ramp")


@dataclass(frozen=True)
class LinkSpec:
    """One robot's radio: total mean attempt loss, the bursts' share of it, their mean length."""

    mean_loss: float  # long-run attempt failure probability, [0, MAX_MEAN_LOSS]
    burst_fraction: float  # fraction of time in bursts (every attempt fails there), <= mean_loss
    burst_mean_ms: float

    @property
    def good_loss(self) -> float:
        """Attempt loss outside bursts, so that the long-run rate is ``mean_loss``."""
        if self.burst_fraction >= 1.0:
            return 0.0
        return max(0.0, (self.mean_loss - self.burst_fraction) / (1.0 - self.burst_fraction))


@dataclass(frozen=True)
class Perturbation:
    """What a perturbed mission changes from nominal (see the module docstring)."""

    pose_factor: float
    imu_factors: tuple[float, ...]  # one per robot of TEAM
    encoder_factor: float
    links: tuple[LinkSpec, ...]  # one per robot of TEAM
    jitter_max_ms: float
    jitter_fraction: float

    @property
    def ticks_per_rev(self) -> int:
        return max(1, round(NOMINAL_TICKS_PER_REV / self.encoder_factor))


@dataclass(frozen=True)
class RunSpec:
    """One mission of a campaign."""

    index: int  # position in the campaign
    seed: int  # the scenario's seed (every emulator stream)
    duration_s: float
    fault: FaultSpec | None = None  # None: a fault-free mission
    perturbation: Perturbation | None = None  # None: nominal sensors, clean link, no jitter
    robots: tuple[int, ...] = field(default=tuple(r for r, _ in TEAM))

    @property
    def kind(self) -> str:
        """abrupt | ramp | dead | stuck | free"""
        return self.fault.kind if self.fault is not None else "free"

    @property
    def ticks_per_rev(self) -> int:
        return self.perturbation.ticks_per_rev if self.perturbation is not None else NOMINAL_TICKS_PER_REV


def _log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def _stratified_kinds(n: int, rng: np.random.Generator) -> list[str]:
    """n kinds in the proportions of FAULT_MIX, every kind at least once when n allows; shuffled.

    With n >= the number of kinds each kind gets one mission, and the other n − K are shared out
    in proportion to what each kind still lacks of its exact share (largest remainder).
    """
    k_count = len(FAULT_MIX)
    base = 1 if n >= k_count else 0
    want = [(k, max(0.0, w * n - base)) for k, w in FAULT_MIX]
    rest = n - base * k_count
    total = sum(v for _, v in want)
    shares = [(k, rest * v / total if total > 0 else 0.0) for k, v in want]
    counts = {k: base + math.floor(s) for k, s in shares}
    left = n - sum(counts.values())
    by_remainder = sorted(shares, key=lambda ks: (-(ks[1] - math.floor(ks[1])), FAULT_KINDS.index(ks[0])))
    for k, _ in by_remainder[:left]:
        counts[k] += 1
    kinds = [k for k in FAULT_KINDS for _ in range(counts[k])]
    order = rng.permutation(n)
    return [kinds[i] for i in order]


def _perturbation(rng: np.random.Generator) -> Perturbation:
    lo, hi = NOISE_FACTOR_RANGE
    pose = _log_uniform(rng, lo, hi)
    imu = tuple(_log_uniform(rng, lo, hi) for _ in TEAM)
    enc = _log_uniform(rng, lo, hi)
    links = []
    for _ in TEAM:
        mean = float(rng.uniform(0.0, MAX_MEAN_LOSS))
        burst = float(rng.uniform(0.0, mean))
        links.append(LinkSpec(mean, burst, float(rng.uniform(*BURST_MEAN_MS_RANGE))))
    return Perturbation(
        pose_factor=pose,
        imu_factors=imu,
        encoder_factor=enc,
        links=tuple(links),
        jitter_max_ms=float(rng.uniform(*JITTER_MAX_MS_RANGE)),
        jitter_fraction=float(rng.uniform(*JITTER_FRACTION_RANGE)),
    )


def _fault(kind: str, rng: np.random.Generator) -> FaultSpec:
    robot = int(rng.choice([r for r, _ in TEAM]))
    wheel = "right" if rng.random() < 0.5 else "left"
    onset = round(float(rng.uniform(*ONSET_RANGE_S)), 3)  # ms resolution: readable, exact in YAML
    zeta = round(float(rng.uniform(*ZETA_RANGE)), 4)
    if kind == "abrupt":
        return FaultSpec(robot, wheel, kind, onset, zeta)
    if kind == "ramp":
        return FaultSpec(robot, wheel, kind, onset, zeta, ramp_s=round(float(rng.uniform(*RAMP_RANGE_S)), 3))
    if kind == "dead":
        return FaultSpec(robot, wheel, kind, onset, 1.0)
    if kind == "stuck":
        return FaultSpec(robot, wheel, kind, onset, 0.0, duty=round(float(rng.uniform(*STUCK_DUTY_RANGE)), 4))
    raise ParameterError(f"unknown campaign fault kind {kind!r}; expected one of {FAULT_KINDS}")


def generate_campaign(
    seed: int, n_faulty: int, n_free: int, perturb_faulty: bool = False
) -> list[RunSpec]:
    """The campaign's missions, faulty ones first (indices 0..n_faulty-1), then fault-free ones."""
    if n_faulty < 0 or n_free < 0:
        raise ParameterError(f"mission counts must be >= 0, got {n_faulty} faulty, {n_free} fault-free")
    if seed < 0:
        raise ParameterError(f"the campaign seed must be >= 0, got {seed}")
    root = np.random.SeedSequence(seed)
    kinds = _stratified_kinds(n_faulty, np.random.default_rng(root.spawn(1)[0]))
    streams = np.random.SeedSequence(seed, spawn_key=(1,)).spawn(n_faulty + n_free)
    runs: list[RunSpec] = []
    for i, ss in enumerate(streams):
        rng = np.random.default_rng(ss)
        run_seed = int(rng.integers(0, 2**31 - 1))
        if i < n_faulty:
            fault = _fault(kinds[i], rng)
            perturbation = _perturbation(rng) if perturb_faulty else None
            duration = round(min(MAX_DURATION_S, fault.complete_s + AFTER_FAULT_S), 2)
            runs.append(RunSpec(i, run_seed, duration, fault, perturbation))
        else:
            runs.append(RunSpec(i, run_seed, FAULT_FREE_DURATION_S, None, _perturbation(rng)))
    return runs


def scenario_dict(spec: RunSpec) -> dict[str, object]:
    """The scenario of one mission as the plain mapping :func:`scenario_yaml` writes."""
    p = spec.perturbation
    robots: list[dict[str, object]] = []
    for i, (rid, pose) in enumerate(TEAM):
        robot: dict[str, object] = {"id": rid, "pose": list(pose)}
        if p is not None:
            link = p.links[i]
            robot["sensors"] = {
                "imu": {"accel_noise": NOMINAL_ACCEL * p.imu_factors[i],
                        "gyro_noise": NOMINAL_GYRO * p.imu_factors[i]},
            }
            robot["link"] = {
                "loss": link.good_loss,
                "burst": {"fraction": link.burst_fraction, "mean_ms": link.burst_mean_ms, "loss": 1.0}
                if link.burst_fraction > 0 else None,
            }
        robots.append(robot)
    out: dict[str, object] = {
        "name": f"campaign-{spec.index:03d}-{spec.kind}",
        "description": describe(spec),
        "seed": spec.seed,
        "duration": spec.duration_s,
        "tick_ms": 10,
        "pose": True,
    }
    if p is not None:
        out["arrival_jitter"] = {"max_ms": p.jitter_max_ms, "fraction": p.jitter_fraction}
        out["defaults"] = {
            "sensors": {
                "pose": {"noise_xy": NOMINAL_POSE_XY * p.pose_factor,
                         "noise_heading": NOMINAL_POSE_HEADING * p.pose_factor},
                "encoders": {"ticks_per_rev": p.ticks_per_rev},
            }
        }
    out["robots"] = robots
    f = spec.fault
    if f is not None:
        fault: dict[str, object] = {"robot": f.robot, "wheel": f.wheel, "at": f.onset_s}
        if f.kind in ("abrupt", "ramp"):
            fault.update(kind="loce", loce=f.zeta, ramp=f.ramp_s)
        elif f.kind == "dead":
            fault.update(kind="dead")
        else:
            fault.update(kind="stuck", duty=f.duty)
        out["faults"] = [fault]
    return out


def scenario_yaml(spec: RunSpec) -> str:
    """The scenario file of one mission (parsed by :func:`sim_robot.scenario.parse_scenario`)."""
    return yaml.safe_dump(scenario_dict(spec), sort_keys=False, default_flow_style=None)


def describe(spec: RunSpec) -> str:
    """One line saying what the mission is (for tables, progress and errors)."""
    f = spec.fault
    if f is None:
        head = "fault-free"
    elif f.kind == "abrupt":
        head = f"robot {f.robot} {f.wheel}: abrupt LOCE zeta {f.zeta:.2f} at {f.onset_s:.2f} s"
    elif f.kind == "ramp":
        head = (f"robot {f.robot} {f.wheel}: LOCE ramp to zeta {f.zeta:.2f} over {f.ramp_s:.1f} s "
                f"from {f.onset_s:.2f} s")
    elif f.kind == "dead":
        head = f"robot {f.robot} {f.wheel}: dead motor at {f.onset_s:.2f} s"
    else:
        head = f"robot {f.robot} {f.wheel}: motor stuck at duty {f.duty:+.2f} at {f.onset_s:.2f} s"
    p = spec.perturbation
    if p is None:
        return head
    loss = max(link.mean_loss for link in p.links)
    return (f"{head}; noise x pose {p.pose_factor:.2f} imu {min(p.imu_factors):.2f}-{max(p.imu_factors):.2f} "
            f"enc {p.encoder_factor:.2f}; loss <= {100 * loss:.0f} %; "
            f"jitter {100 * p.jitter_fraction:.0f} % of frames <= {p.jitter_max_ms:.0f} ms")


def spec_from_dict(d: dict[str, object]) -> RunSpec:
    """A RunSpec from its ``dataclasses.asdict`` form (bench/fdi.py --out FILE.json keeps them)."""
    fault = d.get("fault")
    pert = d.get("perturbation")
    p = None
    if isinstance(pert, dict):
        p = Perturbation(
            pose_factor=float(pert["pose_factor"]),
            imu_factors=tuple(float(v) for v in pert["imu_factors"]),
            encoder_factor=float(pert["encoder_factor"]),
            links=tuple(LinkSpec(**link) for link in pert["links"]),
            jitter_max_ms=float(pert["jitter_max_ms"]),
            jitter_fraction=float(pert["jitter_fraction"]),
        )
    return RunSpec(
        index=int(d["index"]),  # type: ignore[call-overload]
        seed=int(d["seed"]),  # type: ignore[call-overload]
        duration_s=float(d["duration_s"]),  # type: ignore[arg-type]
        fault=FaultSpec(**fault) if isinstance(fault, dict) else None,
        perturbation=p,
        robots=tuple(int(r) for r in d.get("robots", [r for r, _ in TEAM])),  # type: ignore[union-attr]
    )
