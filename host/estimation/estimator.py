"""Fault detection, isolation and LOCE estimation for B robots (docs/model.md §4-6, link-aware).

Per tick, for every robot: predict its three EKFs with the healthy-motor wheel speeds η_in; if a
usable measurement arrived, update them, multiply the hypothesis probabilities by the innovation
likelihoods (log domain, floored) and advance the persistence counters; if not, stop there: the
probabilities, counters and decisions stay exactly as they were (the tick is recorded as a gap).

Decisions (all counters count *measured* samples only):

* detected  - 1 − σ_0 ≥ detect_probability, and the more probable fault filter's ζ̂ = 1 − θ̂ ≥
  min_zeta, for detect_samples consecutive samples;
* isolated  - the larger fault hypothesis m ∈ {right, left} has σ_m ≥ isolate_probability for
  isolate_samples consecutive samples; it then stays isolated (and can switch side only by the
  same rule) until recover_samples consecutive samples without detection clear it (recovery);
* ζ         - 1 − θ̂_m of the isolated filter only (0 if none), clipped to [0, 1]; held at its value
  once a severe fault is confirmed (the robot is then stopped; its data no longer tell θ);
* severity  - :func:`host.estimation.severity.classify` of ζ; severe_confirmed once severe held for
  severe_samples consecutive samples.

About η_in (docs/model.md §10): the caller passes the wheel speed a *healthy* motor reaches for the duty
actually commanded (:class:`host.control.motor_model.HealthyMotorTwin`, first-order electro-mechanical
lag included), not the SMC's speed setpoint.  A setpoint would make θ̂ drift back to 1 as soon as the
SMC compensates (actual speed = setpoint ⇒ "healthy"); the healthy response to the duty keeps
actual ≈ θ · η_in whatever the duty, so θ̂ stays at the true effectiveness.  The twin also gives
the drive-induced part of η_in (d_mean, d_end): θ then scales that part only and the gear friction's
share is left alone, which removes the small downward bias friction puts on θ̂ (ζ̂ 0.411 → 0.400
for a 40 % fault in the closed-loop test); without it the model is the paper's u_e = θ u.
The duty is the one the robot reports it applied when its telemetry says so
(Measurement.applied_duty), so a lost or expired command is not mistaken for a loss of
effectiveness.

Measurements: y = (x, y, φ, ω_R, ω_L, g_z) (M = 6, process_model), any subset per robot and step,
NaN marking what was not measured; EkfConfig.measure_pose / measure_wheel_speeds / measure_gyro
switch whole sensors off (the paper's pose-only bank: wheels and gyro off).  The gyro row carries
the bias state b.  R is diagonal per robot, (B, 6): the configured values (noise.mode "fixed") or
the noise adapter's (host.estimation.noise, "adaptive"), which is fed after every update with the
innovations of the most probable filter (host/estimation/noise_contract.md).

Consistency (read after each step; docs/estimator.md): ``innovation`` (B, 3, 6) the scalar-sequential
innovations of each filter, ``innovation_var`` (B, 3, 6) their variances, ``nis`` (B, 3) the
normalised innovation squared Σ ν²/S over the measured components (χ² with ``dof`` degrees of
freedom on a consistent filter), ``dof`` (B,) how many components were fused, ``r`` (B, 6) the R
diagonal used; NaN (dof 0) for robots without an update this step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from host.errors import EstimatorError
from host.estimation import est_kernel
from host.estimation import process_model as pm
from host.estimation.bank import EkfBank, make_bank, measurement_noise
from host.estimation.bank_kernel import CompiledBank, make_batched_bank
from host.estimation.config import EstimatorConfig
from host.estimation.est_kernel import StepKernel, make_step_kernel
from host.estimation.hypothesis import mix, update_probabilities
from host.estimation.severity import Severity, classify

NO_FAULT, RIGHT_WHEEL, LEFT_WHEEL = 0, 1, 2


@dataclass(slots=True)
class Diagnosis:
    """One robot's estimator output for one tick: a read-only snapshot (slots, not frozen, for speed)."""

    robot: int  # row index in the estimator
    initialised: bool  # a first measurement has arrived
    measured: bool  # this tick had a usable measurement
    probabilities: np.ndarray  # (3,) σ_0 fault-free, σ_R, σ_L; sums to 1
    p_fault: float  # 1 − σ_0
    detected: bool
    isolated: int  # NO_FAULT, RIGHT_WHEEL or LEFT_WHEEL
    theta_hat: np.ndarray  # (2,) θ̂_R of the right filter, θ̂_L of the left filter
    zeta: float  # LOCE factor from the isolated filter only, 0 if nothing is isolated
    severity: Severity
    severe_confirmed: bool
    pose: np.ndarray  # (3,) probability-weighted (x, y, φ)
    pose_cov: np.ndarray  # (3, 3) probability-weighted covariance of the pose
    gap_count: int  # ticks without a usable measurement so far
    pose_tuple: tuple[float, float, float]  # pose as Python floats (for scalar control code)
    theta_tuple: tuple[float, float]  # theta_hat as Python floats


def input_variance(omega0: np.ndarray, end: np.ndarray, dt: float, sigma_t: np.ndarray,
                   kappa: np.ndarray, rho: float, theta: np.ndarray | None = None,
                   drive0: np.ndarray | None = None, drive_end: np.ndarray | None = None) -> np.ndarray:
    """:func:`input_variance_reference`, compiled (host.estimation.est_kernel, the same floats) when the
    kernel loads and theta is given; else the numpy reference."""
    if theta is not None and drive0 is not None and drive_end is not None:
        lib = est_kernel.helpers()
        if lib is not None:
            return est_kernel.input_variance(lib, omega0, end, dt, sigma_t, kappa, rho, theta, drive0,
                                             drive_end)
    return input_variance_reference(omega0, end, dt, sigma_t, kappa, rho, theta, drive0, drive_end)


def input_variance_reference(omega0: np.ndarray, end: np.ndarray, dt: float, sigma_t: np.ndarray,
                             kappa: np.ndarray, rho: float, theta: np.ndarray | None = None,
                             drive0: np.ndarray | None = None, drive_end: np.ndarray | None = None
                             ) -> np.ndarray:
    """The variance the healthy-motor twin's own uncertainty adds to a sample's wheel and gyro rows,
    (B, 6) (pose rows 0), or (B, 3, 6) per filter when theta is given.  Two terms (docs/estimator.md,
    "Input uncertainty"):

    * **timing.**  The twin switches the duty and is sampled at the interval's nominal ends; the
      robot switches when the command arrives and samples then (the gyro on its own IMU clock), a
      few ms off, differently per exchange (retries, the team's radio order).  A sample δ off sees
      ω + δ ω̇; with ω̇ ≈ (end − omega0) / dt and δ ~ (0, σ_t²) (one δ for both wheels):
      (σ_t,w ω̇_m)² on wheel m, (σ_t,g ρ (ω̇_R − ω̇_L))² on the gyro.  Zero in a steady state; in a
      hard braking step a 2 ms error is ~15 gyro standard deviations.
    * **gain.**  The twin's speed is right to a fraction κ (measured on the emulator: 0.3 % at
      8 rad/s, where the yaw rate is then 2 % off): (κ_w u_m)² on wheel m and (κ_g ρ (u_R − u_L))²
      on the gyro, u = end.  Zero when standing; driving straight the gyro keeps its full weight.

    Both terms are errors of the twin's drive response, which a loss of effectiveness scales: with
    theta (B, 3) (each filter's prior θ; filter 0's is 1) and the drive parts drive0, drive_end (B, 2)
    of omega0 and end, filter j's speeds are its effective ones, u + (θ_j − 1) d on its own wheel
    (0 where stalled, process_model's stall rule), so a fault filter whose wheel has stopped is not
    widened by the speed the healthy twin would have (a dead motor's gyro kept 1/100 of its weight).

    omega0, end (B, 2) the twin's (right, left) speeds at the interval's start and end (rad/s), dt
    its length (s), sigma_t (2,) (wheels, gyro) in s, kappa (2,) (wheels, gyro), rho = r / 2L.
    """
    if theta is not None:
        if drive0 is None or drive_end is None:
            raise EstimatorError("input_variance: theta needs drive0 and drive_end")
        on = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])  # (3, 2) filter j scales wheel w

        def eff(u: np.ndarray, d: np.ndarray) -> np.ndarray:  # (B, 2) -> (B, 3, 2), stall rule
            ue = u[:, None, :] + (theta - 1.0)[:, :, None] * on * d[:, None, :]
            return np.where(ue * u[:, None, :] > 0.0, ue, 0.0)

        start_e, end_e = eff(omega0, drive0), eff(end, drive_end)  # (B, 3, 2)
        slope = (end_e - start_e) / dt
        out = np.zeros((*end_e.shape[:2], pm.DIM_Y))
        out[..., 3:5] = (sigma_t[0] * slope) ** 2 + (kappa[0] * end_e) ** 2
        out[..., 5] = ((sigma_t[1] * rho * (slope[..., 0] - slope[..., 1])) ** 2
                       + (kappa[1] * rho * (end_e[..., 0] - end_e[..., 1])) ** 2)
        return out
    slope = (end - omega0) / dt  # (B, 2) rad/s²
    out = np.zeros((slope.shape[0], pm.DIM_Y))
    out[:, 3:5] = (sigma_t[0] * slope) ** 2 + (kappa[0] * end) ** 2
    out[:, 5] = ((sigma_t[1] * rho * (slope[:, 0] - slope[:, 1])) ** 2
                 + (kappa[1] * rho * (end[:, 0] - end[:, 1])) ** 2)
    return out


class FaultEstimator:
    """The EKF banks and hypothesis tests of B robots; see the module docstring."""

    def __init__(self, n_robots: int, cfg: EstimatorConfig, r: float, L: float,
                 compiled: bool | None = None) -> None:
        """compiled: None (the default) runs the step compiled (host.estimation.est_kernel) when the
        kernel loads, ``DAFTC_ESTIMATOR`` is not ``numpy`` and the kernel's self check passes for cfg;
        False always runs the numpy reference; True the kernel whenever it loads, without the self
        check (the check itself, tests)."""
        if n_robots < 1:
            raise EstimatorError(f"need at least one robot, got {n_robots}")
        self.n = n_robots
        self.cfg = cfg
        # "batched": compiled (host.estimation.bank_kernel) when the kernel builds, else numpy
        self.bank: EkfBank = (make_batched_bank(n_robots, cfg.ekf, r, L) if cfg.backend == "batched"
                              else make_bank(cfg.backend, n_robots, cfg.ekf, r, L))
        self.dim_y = pm.DIM_Y
        e = cfg.ekf
        off = [not e.measure_pose] * 3 + [not e.measure_wheel_speeds] * 2 + [not e.measure_gyro]
        self._off = np.array(off)  # (6,) components switched off by the configuration
        self.r_initial = measurement_noise(cfg.ekf)  # (6,)
        self.noise = None
        if cfg.noise.mode == "adaptive":
            from host.estimation.noise import NoiseAdapter

            self.noise = NoiseAdapter(n_robots, self.r_initial, cfg.noise)
        self.initial_pose = np.zeros((n_robots, 3))  # (B, 3) where a robot starts when its first sample
        # has no pose (no localisation): the caller sets the mission's start poses
        shape = (n_robots, pm.N_FILTERS, pm.DIM_Y)
        self.innovation = np.full(shape, np.nan)  # (B, 3, 6)
        self.innovation_var = np.full(shape, np.nan)  # (B, 3, 6)
        self.nis = np.full((n_robots, pm.N_FILTERS), np.nan)  # (B, 3)
        self.dof = np.zeros(n_robots, dtype=int)  # (B,)
        self.r_used = np.broadcast_to(self.r_initial, (n_robots, pm.DIM_Y)).copy()  # (B, 6)
        self._r_fixed = self.r_used.copy()  # (B, 6) the configured R (noise.mode fixed)
        self.sigma = np.full((n_robots, pm.N_FILTERS), 1.0 / pm.N_FILTERS)  # (B, 3)
        self.sigma[:, 0] = 1.0 - 2.0 * cfg.hypothesis.probability_floor
        self.sigma[:, 1:] = cfg.hypothesis.probability_floor
        self.initialised = np.zeros(n_robots, dtype=bool)
        self.measured = np.zeros(n_robots, dtype=bool)
        self.detect_run = np.zeros(n_robots, dtype=int)
        self.iso_candidate = np.zeros(n_robots, dtype=int)
        self.iso_run = np.zeros(n_robots, dtype=int)
        self.isolated = np.zeros(n_robots, dtype=int)
        self.clear_run = np.zeros(n_robots, dtype=int)
        self.severe_run = np.zeros(n_robots, dtype=int)
        self.settle_left = np.zeros(n_robots, dtype=int)  # (B,) samples left with θ's variance floor
        self.zeta_hold = np.full(n_robots, np.nan)  # (B,) ζ̂ held since a severe fault was confirmed
        self.gap_count = np.zeros(n_robots, dtype=int)
        self.pose = np.zeros((n_robots, 3))
        self.pose_cov = np.zeros((n_robots, 3, 3))
        self._all_rows = np.arange(n_robots)
        self._restarted = np.zeros(n_robots, dtype=bool)  # restart(): keep the gyro bias at re-init
        self.rho = r / (2.0 * L)
        # restart() after a gap of unknown input: the twin's wheel-speed error σ (B, 2) in rad/s, which
        # decays with the motor's time constant input_tau (B,) s (docs/estimator.md, "Unknown input")
        self.input_sigma = np.zeros((n_robots, 2))
        self.input_tau = np.ones(n_robots)
        self._snapshot()
        self._kernel: StepKernel | None = None
        self._kernel_ticks = 0  # steps the kernel did (the self check counts them)
        if compiled is None:
            self._kernel = make_step_kernel(self) if est_kernel.wanted() else None
        elif compiled:
            lib = est_kernel.load()
            if lib is not None and isinstance(self.bank, CompiledBank):
                self._kernel = StepKernel(self, lib)

    @property
    def compiled(self) -> bool:
        """Whether steps run compiled (host.estimation.est_kernel) where the kernel covers them."""
        return self._kernel is not None

    def reset_robot(self, robot: int) -> None:
        """Forget robot's estimate; it restarts from its next measurement (used on readmission)."""
        h = self.cfg.hypothesis
        self.initialised[robot] = False
        self._initialised_list[robot] = False  # what diagnosis() reads, as before the next step
        self._restarted[robot] = False
        self.sigma[robot] = (1.0 - 2.0 * h.probability_floor, h.probability_floor, h.probability_floor)
        for arr in (self.detect_run, self.iso_candidate, self.iso_run, self.isolated, self.clear_run,
                    self.severe_run, self.settle_left):
            arr[robot] = 0
        self.zeta_hold[robot] = np.nan
        self.input_sigma[robot] = 0.0

    def raise_noise_floor(self, robot: int, floor: np.ndarray) -> None:
        """Robot's measurement noise R (6,) never goes below floor (6,) (NaN or <= 0: unchanged): the
        sensor noise a calibration measured at rest (host.calibrate.model.noise_floor).  Fixed R:
        max(configured, floor); adaptive: the adapter's floor for that robot (NoiseAdapter.raise_floor)."""
        f = np.asarray(floor, dtype=float)
        if f.shape != (pm.DIM_Y,):
            raise EstimatorError(f"noise floor must have shape ({pm.DIM_Y},), got {f.shape}")
        if self.noise is not None:
            self.noise.raise_floor(robot, f)
        else:
            use = np.isfinite(f) & (f > 0.0)
            self._r_fixed[robot] = np.where(use, np.maximum(self._r_fixed[robot], f), self._r_fixed[robot])
        self.r_used[robot] = self.r[robot]

    @property
    def r(self) -> np.ndarray:
        """The diagonal R per robot the next update uses, (B, 6)."""
        return self._r_fixed if self.noise is None else self.noise.r

    def restart(self, robot: int, input_sigma: tuple[float, float] | None = None,
                input_tau: float = 0.0) -> None:
        """Restart robot's filters at its next measurement; probabilities, decisions and the gyro bias
        estimate are kept (the input gate's restart after a long gap with unknown input).

        input_sigma (σ_R, σ_L) rad/s: how far the healthy-motor twin's wheel speeds may be from the
        robot's at that measurement (the robot applied some of the gap's commands, which ones is
        unknown); the error decays with the motor's time constant input_tau (s), so from then on
        the wheel rows get (σ_m e^{−t/τ})² and the gyro row (ρ (σ_R + σ_L) e^{−t/τ})² added to R
        (None or τ <= 0: nothing added, the rule before).
        """
        self.initialised[robot] = False
        self._initialised_list[robot] = False
        self._restarted[robot] = True
        if input_sigma is not None and input_tau > 0.0:
            self.input_sigma[robot] = input_sigma
            self.input_tau[robot] = input_tau
        else:
            self.input_sigma[robot] = 0.0

    def step(self, y: np.ndarray, measured: np.ndarray, u_mean: np.ndarray, u_end: np.ndarray,
             dt: float, d_mean: np.ndarray | None = None, d_end: np.ndarray | None = None,
             u_gyro: np.ndarray | None = None, d_gyro: np.ndarray | None = None,
             r_input: np.ndarray | None = None) -> None:
        """Advance every robot by dt.

        y (B, M) measurements in the M = 6 layout (x, y, φ, ω_R, ω_L, g_z), NaN where a component was
        not measured (a narrower y, (B, 3) or (B, 5), is the leading components; the rest count as not
        measured); rows where measured (B,) is False are ignored.  u_mean (B, 2) healthy-motor wheel
        speeds averaged over the interval, u_end (B, 2) the input the wheel-speed rows compare with
        (at the sample, or averaged over it), u_gyro (B, 2) the one the gyro row compares with (None:
        u_end), dt > 0 seconds; d_mean, d_end, d_gyro (B, 2) their drive-induced parts (None: the
        paper's model, θ scales all of η_in); r_input (B, 6), or (B, 3, 6) per filter, the variance
        the input's own uncertainty adds to this step's measurements (:func:`input_variance`; None:
        none): it is added to R in the filters' S and to H P Hᵀ for the noise adapter, so it is never
        learnt as sensor noise.
        """
        if (y.ndim != 2 or y.shape[0] != self.n or y.shape[1] > self.dim_y or measured.shape != (self.n,)
                or u_mean.shape != (self.n, 2)):
            raise EstimatorError(
                f"shapes: y {y.shape} (want {(self.n, self.dim_y)}), measured {measured.shape}, "
                f"u_mean {u_mean.shape}")
        two = (self.n, 2)
        for name, arr in (("u_end", u_end), ("d_mean", d_mean), ("d_end", d_end), ("u_gyro", u_gyro),
                          ("d_gyro", d_gyro)):
            if arr is not None and (arr.shape if isinstance(arr, np.ndarray) else np.shape(arr)) != two:
                raise EstimatorError(f"shapes: {name} {np.shape(arr)} (want {two})")  # the compiled bank
                # reads them blindly
        r_shapes = ((self.n, pm.DIM_Y), (self.n, pm.N_FILTERS, pm.DIM_Y))
        if r_input is not None and np.shape(r_input) not in r_shapes:
            raise EstimatorError(f"shapes: r_input {np.shape(r_input)} (want {(self.n, pm.DIM_Y)} or "
                                 f"{(self.n, pm.N_FILTERS, pm.DIM_Y)})")
        if not dt > 0:
            raise EstimatorError(f"dt must be > 0, got {dt!r}")
        if measured.dtype != np.bool_:  # an int mask: ~ would be the bitwise not (gap counts of -1, -2)
            measured = measured != 0
        if y.shape[1] < self.dim_y:
            y = np.concatenate([y, np.full((self.n, self.dim_y - y.shape[1]), np.nan)], axis=1)
        kernel = self._kernel
        if (kernel is not None and (self.noise is None or self.noise._ready_all)
                and isinstance(self.bank, CompiledBank)):  # (a caller may have swapped the bank)
            # the compiled step (est_kernel.c): the same floats; None when this tick needs the
            # reference below (a robot's first sample), and then nothing has been changed
            u_w = u_mean if u_end is None else u_end
            u_g = u_w if u_gyro is None else u_gyro
            d_m = u_mean if d_mean is None else d_mean
            d_w = u_w if d_end is None else d_end
            d_g = (d_end if u_gyro is None else d_gyro)
            out = kernel.step(y, measured, u_mean, u_w, dt, d_m, d_w, u_g, u_g if d_g is None else d_g,
                              r_input, self.bank._q_ptr(dt))
            if out is not None:
                self._kernel_ticks += 1
                k = int(np.count_nonzero(self.measured))
                bank = self.bank
                bank.innov, bank.var, bank.hph = (bank._innov[:k], bank._var[:k],  # type: ignore[attr-defined]
                                                  bank._hph[:k])  # type: ignore[attr-defined]
                if self.noise is not None and not self.noise._seen_all:
                    self.noise._seen_all = bool(self.noise._seen.all())
                self._snapshot_arrays(*out)
                return
        if self._off.any():
            y = y.copy()
            y[:, self._off] = np.nan
        finite = np.isfinite(y)
        measured = measured & finite.any(axis=1)
        self.measured[:] = measured  # in place: the compiled step holds its address
        self.gap_count += ~measured
        was_initialised = self.initialised.copy()
        running = was_initialised.nonzero()[0]
        self.bank.predict(u_mean, dt, running, d_mean)
        first = (measured & ~was_initialised).nonzero()[0]
        if len(first):
            for i in first:
                if finite[i, :3].all():
                    pose = y[i, :3]
                elif self._restarted[i]:  # no pose to restart at: keep the filters' own (dead reckoning)
                    pose = self.bank.states()[i, 0, :3].copy()
                else:
                    pose = self.initial_pose[i]
                self.bank.initialise(int(i), pose, keep_bias=self._restarted[i])
            self.initialised[first] = True
            self._restarted[first] = False
        rows = (measured & was_initialised).nonzero()[0]  # measured, and not initialised just now
        r_input = self._unknown_input(r_input, was_initialised, dt)
        zeta = None
        self.innovation.fill(np.nan)
        self.innovation_var.fill(np.nan)
        self.nis.fill(np.nan)
        self.dof.fill(0)
        if len(rows):
            ref = self.sigma[rows].argmax(axis=1)  # (k,) the reference filter: most probable before
            if r_input is None:
                r_now = self.r
            elif r_input.ndim == 3:  # per filter (B, 3, 6)
                r_now = self.r[:, None, :] + r_input
            else:
                r_now = self.r + r_input
            if r_now.ndim == 3:  # logged: the reference filter's R of the updated rows
                self.r_used[rows] = r_now[rows, ref]
            else:
                self.r_used[:] = r_now
            loglik = self.bank.update(y, u_end, u_end if u_gyro is None else u_gyro, rows, r_now, d_end,
                                      d_end if u_gyro is None else d_gyro)
            bank = self.bank
            self.innovation[rows] = bank.innov
            self.innovation_var[rows] = bank.var
            ok = finite[rows]  # (k, 6)
            self.dof[rows] = ok.sum(axis=1)
            self.nis[rows] = np.where(ok[:, None, :], bank.innov * bank.innov / bank.var, 0.0).sum(axis=2)
            if self.noise is not None:
                # a robot whose fault is detected but not isolated has no consistent filter: its
                # innovations carry the fault, so they must not be learnt as noise (frozen meanwhile)
                p_fault = 1.0 - self.sigma[rows, 0]
                suspect = (p_fault > 0.5) & (self.isolated[rows] == NO_FAULT)
                if suspect.any():
                    self.noise.freeze(rows[suspect])
                if (~suspect).any():
                    self.noise.thaw(rows[~suspect])
                k = np.arange(len(rows))
                if r_input is None:
                    hph = bank.hph[k, ref]
                else:
                    hph = bank.hph[k, ref] + (r_input[rows, ref] if r_input.ndim == 3 else r_input[rows])
                self.noise.observe(rows, bank.innov[k, ref], hph, ok)
            floor = self.cfg.hypothesis.probability_floor
            if self.noise is not None and not self.noise.startup_done[rows].all():
                # while a robot's noise is still being learnt (its start-up window), its R is
                # provisional and so is any likelihood: the filters run, the test waits
                calibrating = ~self.noise.startup_done[rows]
                loglik = np.where(calibrating[:, None], 0.0, loglik)
            if len(rows) == self.n:  # every robot (the usual tick): no gather, the same values
                self.sigma[:] = update_probabilities(self.sigma, loglik, floor)
            else:
                self.sigma[rows] = update_probabilities(self.sigma[rows], loglik, floor)
            zeta = self._decide(rows)
        self._snapshot(zeta)

    def widen_input(self, robot: int, input_sigma: tuple[float, float], input_tau: float) -> None:
        """Like :meth:`restart`'s input_sigma without the restart: a sample arrived whose robot applied
        commands the host cannot name (an ambiguous gap: no applied-duty report), so from now on the
        twin may be σ off, decaying with τ; a larger σ already pending is kept."""
        if input_tau > 0.0:
            self.input_sigma[robot] = np.maximum(self.input_sigma[robot], input_sigma)
            self.input_tau[robot] = input_tau

    def _unknown_input(self, r_input: np.ndarray | None, running: np.ndarray, dt: float
                       ) -> np.ndarray | None:
        """r_input plus the twin's error after a restart with unknown input (:meth:`restart`): the
        error of each running robot decays by e^{−dt/τ} first (it is the error at this step's sample)."""
        sig = self.input_sigma
        if not sig.any():
            return r_input
        live = running & (sig > 0.0).any(axis=1)  # (B,) decays only once the filters restarted
        if not live.any():
            return r_input
        sig[live] *= np.exp(-dt / self.input_tau[live])[:, None]
        sig[sig < 1e-4] = 0.0  # negligible against any wheel or gyro noise: done
        extra = np.zeros((self.n, pm.DIM_Y))
        extra[live, 3:5] = sig[live] ** 2
        extra[live, 5] = (self.rho * sig[live].sum(axis=1)) ** 2
        if r_input is None:
            return extra
        return r_input + (extra[:, None, :] if r_input.ndim == 3 else extra)

    def _snapshot(self, zeta: np.ndarray | None = None) -> None:
        """Freeze this tick's outputs for all robots (diagnosis() only slices them); zeta (B,) is
        :meth:`_zeta` of the current state if the caller has it already."""
        states = self.bank.states()
        mean, cov = mix(states, self.bank.covariances(), self.sigma)
        self._snapshot_arrays(mean[:, :3], cov[:, :3, :3], self.sigma.copy(),
                              states[:, 1:, 3].copy(),  # (B, 2): right filter's θ_R, left filter's θ_L
                              self._zeta() if zeta is None else zeta)

    def _snapshot_arrays(self, pose: np.ndarray, pose_cov: np.ndarray, sigma: np.ndarray, theta: np.ndarray,
                         zeta: np.ndarray) -> None:
        """Keep this tick's outputs: pose (B, 3), pose_cov (B, 3, 3), sigma (B, 3), theta (B, 2) and
        zeta (B,) (arrays of this tick alone), and the per-robot lists diagnosis() reads."""
        self.pose = pose
        self.pose_cov = pose_cov
        self._sigma_out = sigma
        self._theta_out = theta
        self._zeta_out = zeta
        self._pose_list = self.pose.tolist()
        self._theta_list = self._theta_out.tolist()
        self._zeta_list = self._zeta_out.tolist()
        self._detected_list = (self.detect_run >= self.cfg.hypothesis.detect_samples).tolist()
        self._severe_list = (self.severe_run >= self.cfg.severity.severe_samples).tolist()
        self._isolated_list = self.isolated.tolist()
        self._p_fault_list = (1.0 - self.sigma[:, 0]).tolist()
        self._initialised_list = self.initialised.tolist()
        self._measured_list = self.measured.tolist()
        self._gap_list = self.gap_count.tolist()

    def _decide(self, rows: np.ndarray) -> np.ndarray:
        """Advance the decisions of rows (int indices, shape (k,)); returns :meth:`_zeta` of all
        robots after the new isolation, shape (B,)."""
        # all robots (the usual tick): views instead of gathers, the same values
        sel: slice | np.ndarray = slice(None) if len(rows) == self.n else rows
        h = self.cfg.hypothesis
        s = self.sigma[sel]  # (k, 3)
        p_fault = 1.0 - s[:, 0]
        det = p_fault >= h.detect_probability
        if h.min_zeta > 0.0 and det.any():
            # the leading fault filter must also say the loss is real: a θ̂ within min_zeta of 1 is
            # the size of the twin's own error (its gain is right to a few %), not a fault
            states = self.bank.states()[sel]  # (k, 3, 5)
            lead = np.where(s[:, 1] >= s[:, 2], 1, 2)
            theta_lead = states[np.arange(len(lead)), lead, 3]
            det = det & (1.0 - theta_lead >= h.min_zeta)
        if not det.any() and not self.isolated[sel].any():
            # the usual tick of a healthy team: nothing detected, nothing isolated; the general rules
            # below then reduce to exactly these assignments (the *_samples counts are >= 1)
            self.detect_run[sel] = 0
            self.iso_run[sel] = 0
            self.iso_candidate[sel] = NO_FAULT
            self.clear_run[sel] += 1
            self.severe_run[sel] = 0
            return self._zeta()
        detect_run = np.where(det, self.detect_run[sel] + 1, 0)
        self.detect_run[sel] = detect_run
        detected = detect_run >= h.detect_samples
        right_first = s[:, 1] >= s[:, 2]
        cand = np.where(right_first, RIGHT_WHEEL, LEFT_WHEEL)
        cand_ok = detected & (np.where(right_first, s[:, 1], s[:, 2]) >= h.isolate_probability)
        same = cand == self.iso_candidate[sel]
        iso_run = np.where(cand_ok, np.where(same, self.iso_run[sel] + 1, 1), 0)
        self.iso_run[sel] = iso_run
        iso_candidate = np.where(cand_ok, cand, NO_FAULT)
        self.iso_candidate[sel] = iso_candidate
        isolated = np.where(iso_run >= h.isolate_samples, iso_candidate, self.isolated[sel])
        clear_run = np.where(detected, 0, self.clear_run[sel] + 1)
        self.clear_run[sel] = clear_run
        isolated = np.where(clear_run >= h.recover_samples, NO_FAULT, isolated)
        var = self.cfg.ekf.p_theta_on_isolation
        if var > 0.0:
            # a newly isolated wheel: its filter's θ variance is raised (a covariance reset) and kept at
            # least var for p_theta_settle_samples samples, so θ̂ leaves the value the onset's transient
            # left it at (the model has no wheel inertia: a dead motor's θ̂ sat near 0.4 with σ 0.008
            # while its wheel had already stopped)
            new = (isolated != NO_FAULT) & (isolated != self.isolated[sel])
            settle = np.where(new, self.cfg.ekf.p_theta_settle_samples, self.settle_left[sel])
            settle = np.where(isolated != NO_FAULT, settle, 0)
            for i in np.flatnonzero(settle > 0).tolist():
                self.bank.widen_theta(int(self._all_rows[sel][i]), int(isolated[i]), var)
            self.settle_left[sel] = np.maximum(settle - 1, 0)
        self.isolated[sel] = isolated
        zeta_all = self._zeta()
        sev = self.cfg.severity
        severe = (isolated != NO_FAULT) & (zeta_all[sel] > sev.severe_threshold)
        severe_run = np.where(severe, self.severe_run[sel] + 1, 0)
        self.severe_run[sel] = severe_run
        # a confirmed severe fault holds its ζ̂ from the confirmation on (the robot is then stopped and
        # excluded: with no drive its data no longer tell θ, and θ̂ drifts with the braking transient,
        # measured: a dead motor's ζ̂ 0.96 at confirmation, 0.91 one second later)
        hold = self.zeta_hold[sel]
        hold = np.where(severe_run == sev.severe_samples, zeta_all[sel], hold)
        self.zeta_hold[sel] = np.where(isolated != NO_FAULT, hold, np.nan)
        return self._zeta()

    def _zeta(self) -> np.ndarray:
        """ζ of every robot, shape (B,): 1 − θ̂ of its isolated filter, clipped to [0, 1]; 0 if none."""
        iso = self.isolated
        if not iso.any():
            return np.zeros(self.n)  # what the general expression gives when nothing is isolated
        states = self.bank.states()
        theta = states[self._all_rows, np.maximum(iso, 1), 3]
        zeta = np.where(iso != NO_FAULT, (1.0 - theta).clip(0.0, 1.0), 0.0)
        return np.where(np.isnan(self.zeta_hold), zeta, self.zeta_hold)

    # -- the latest step's outputs as arrays (row order; what diagnoses() holds, without objects) ---

    @property
    def probabilities(self) -> np.ndarray:
        """σ (B, 3) after the latest step (fault-free, right, left); this tick's array."""
        return self._sigma_out

    @property
    def theta_hat(self) -> np.ndarray:
        """θ̂ (B, 2): the right filter's θ_R, the left filter's θ_L; this tick's array."""
        return self._theta_out

    @property
    def zeta(self) -> np.ndarray:
        """ζ (B,): 1 − θ̂ of the isolated filter (held once a severe fault is confirmed), 0 if none."""
        return self._zeta_out

    @property
    def detected(self) -> np.ndarray:
        """(B,) bool: the detection rule held for detect_samples samples (as Diagnosis.detected)."""
        return np.array(self._detected_list, dtype=bool)

    @property
    def severe_confirmed(self) -> np.ndarray:
        """(B,) bool: as Diagnosis.severe_confirmed."""
        return np.array(self._severe_list, dtype=bool)

    def diagnosis(self, robot: int) -> Diagnosis:
        """Robot's outputs after the latest step (arrays are views of this tick's snapshot)."""
        iso = self._isolated_list[robot]
        zeta = self._zeta_list[robot]
        severity = classify(zeta, self.cfg.severity) if iso != NO_FAULT else Severity.HEALTHY
        pose = self._pose_list[robot]
        theta = self._theta_list[robot]
        return Diagnosis(robot, self._initialised_list[robot], self._measured_list[robot],
                         self._sigma_out[robot], self._p_fault_list[robot], self._detected_list[robot], iso,
                         self._theta_out[robot], zeta, severity, self._severe_list[robot], self.pose[robot],
                         self.pose_cov[robot], self._gap_list[robot], (pose[0], pose[1], pose[2]),
                         (theta[0], theta[1]))

    def diagnoses(self) -> list[Diagnosis]:
        """:meth:`diagnosis` of every robot, in row order (the same objects' values, built at once)."""
        sev_cfg = self.cfg.severity
        healthy = Severity.HEALTHY
        sigma, theta_out, pose_arr, cov = self._sigma_out, self._theta_out, self.pose, self.pose_cov
        return [Diagnosis(k, init, meas, sigma[k], pf, det, iso, theta_out[k], zeta,
                          classify(zeta, sev_cfg) if iso != NO_FAULT else healthy, sev, pose_arr[k], cov[k],
                          gap, (pose[0], pose[1], pose[2]), (theta[0], theta[1]))
                for k, (init, meas, pf, det, iso, zeta, sev, gap, pose, theta) in enumerate(zip(
                    self._initialised_list, self._measured_list, self._p_fault_list, self._detected_list,
                    self._isolated_list, self._zeta_list, self._severe_list, self._gap_list, self._pose_list,
                    self._theta_list, strict=True))]
