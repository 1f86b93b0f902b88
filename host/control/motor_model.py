"""The host's DC-motor model: torque → duty (inverse model) and the healthy-motor twin for η_in.

Motor at the wheel (same form as the emulator's, docs/model.md §2/§10):
    τ = drive_gain · θ · duty − damping · ω − τ_c sgn(ω),   drive_gain = k_t V / r_a,
    damping = k_t k_e / r_a + b.

:func:`duty_for_torque` inverts it for the SMC; :class:`HealthyMotorTwin` integrates what a *healthy*
pair of motors on this robot would do for the commanded duties, which is the EKF's η_in (see
host.estimation.estimator for why it is not the SMC setpoint), together with its drive-induced part
(the share a loss of effectiveness scales).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from host.control.config import MotorModelConfig
from host.control.dynamics import WheelDynamics

DUTY_STEPS = 255  # COMMAND.duty_* is an integer in −255..255
_PLUS_MINUS = np.array([1.0, -1.0])  # (2,) forms (a + b, a − b) as a + b·(1, −1)


def duty_for_torque(tau: float, omega: float, motor: MotorModelConfig, theta: float = 1.0,
                    direction_hint: float = 0.0, supply: float | None = None,
                    wheel: WheelMotor | None = None) -> float:
    """Duty in [−1, 1] giving net wheel torque tau at wheel speed omega with effectiveness theta.

    The Coulomb friction sign is sgn(omega), or sgn(direction_hint) when the wheel is at rest;
    supply is the measured battery voltage (None: the nominal v_supply).  wheel is this wheel's
    calibrated motor (host.calibrate; None: the nominal ``motor``): its damping, Coulomb friction
    (hence its dead zone tau_coulomb / drive_gain) and drive gain, scaled by supply / v_ref, replace
    the nominal ones: duty = (τ + D_w ω + c_w sgn ω) / ((g_w V / v_ref) θ).
    """
    sgn = math.copysign(1.0, omega) if omega != 0.0 else (
        math.copysign(1.0, direction_hint) if direction_hint != 0.0 else 0.0)
    if wheel is None:
        needed = tau + motor.damping * omega + motor.tau_coulomb * sgn
        gain = motor.drive_gain if supply is None else motor.k_t * supply / motor.r_a
    else:  # the same form as the nominal k_t V / r_a: the compiled law computes num · V / den for both
        needed = tau + wheel.damping * omega + wheel.tau_coulomb * sgn
        gain = wheel.drive_gain * (motor.v_supply if supply is None else supply) / wheel.v_ref
    duty = needed / (gain * theta)
    return -1.0 if duty < -1.0 else 1.0 if duty > 1.0 else duty


def quantise_duty(duty: float) -> int:
    """Duty fraction → COMMAND integer in −255..255."""
    q = round(duty * DUTY_STEPS)
    return -DUTY_STEPS if q < -DUTY_STEPS else DUTY_STEPS if q > DUTY_STEPS else int(q)


class HealthyMotorTwin:
    """Wheel speeds of B robots' healthy motors under the commanded duties (shape (B, 2)).

    Ignores the Coriolis term (≈1 % of the drive at the team's turn rates) and treats the friction
    sign as constant over a tick; then M̄ η̇ = drive_gain·duty − damping·η − τ_c sgn(η) is linear and
    splits into the sum mode (inertia m11 + m12) and the difference mode (m11 − m12), each solved
    exactly over the tick.  Gives the mean speed over the tick (for the EKF's prediction) and the
    end speed.  The torque limit is not modelled (the stall torque at full duty equals it, so it
    only binds when reversing at full duty).
    """

    def __init__(self, n_robots: int, motor: MotorModelConfig, dyn: WheelDynamics) -> None:
        self.motor = motor
        self.omega = np.zeros((n_robots, 2))  # (B, 2) twin speeds
        self.tau_sum = (dyn.m11 + dyn.m12) / motor.damping  # s
        self.tau_diff = (dyn.m11 - dyn.m12) / motor.damping
        self._damping = motor.damping
        self._factors_dt = math.nan  # the dt of the cached factors (NaN: none yet)
        self._factors_cache = np.ones((2, 1, 2))  # see _factors

    def reset(self, robot: int, omega: tuple[float, float] = (0.0, 0.0)) -> None:
        self.omega[robot] = omega

    def advance(self, duty: np.ndarray, dt: float, supply: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
        """Apply duties (B, 2) in [−1, 1] for dt seconds; returns (mean, end) speeds, each (B, 2)."""
        mean, end = self.step(self.omega, duty, dt, supply)
        self.omega = end
        return mean, end

    def step(self, w0: np.ndarray, duty: np.ndarray, dt: float, supply: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
        """Pure: from speeds w0 (B, 2) under duties (B, 2) for dt seconds -> (mean, end), each (B, 2).

        supply (B,) is each robot's battery voltage (None: the nominal v_supply for all).
        """
        mean, end, _, _ = self.step_parts(w0, w0, duty, dt, supply)
        return mean, end

    def step_parts(self, w0: np.ndarray, wd0: np.ndarray, duty: np.ndarray, dt: float,
                   supply: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
        """Like :meth:`step`, plus the drive-induced part of the speeds.

        The model is linear in its inputs, so the speed splits into the response to the drive alone
        (drive_gain·duty, from wd0) and the response to the gear friction; a loss of effectiveness θ
        scales only the first (docs/model.md §10).  Returns (mean, end, drive_mean, drive_end), each (B, 2).
        """
        m = self.motor
        gain = m.drive_gain if supply is None else (m.k_t / m.r_a) * supply[:, None]
        drive = gain * duty.clip(-1.0, 1.0)
        abs_drive = np.abs(drive)
        moving = np.abs(w0) > 1e-9
        breaks_away = abs_drive > m.tau_coulomb  # the drive beats static friction
        # friction opposes the motion, or the drive at rest (where the drive cannot break away the
        # force is 0 whatever the sign)
        sgn = np.where(moving, np.sign(w0), np.sign(drive))
        force = np.where(moving | breaks_away, drive - m.tau_coulomb * sgn, 0.0)
        # both responses in one pass over 2B rows: the full speeds, then their drive-induced parts
        both = self._modes(np.concatenate((w0, wd0)), np.concatenate((force, drive)) / self._damping, dt)
        n = len(w0)
        wmax = m.omega_max
        mean, end = both[:, :n].clip(-wmax, wmax)
        # a wheel whose speed would cross zero while the drive cannot beat static friction stops
        stuck = (abs_drive <= m.tau_coulomb) & (end * w0 < 0.0)
        end = np.where(stuck, 0.0, end)
        return mean, end, both[0, n:], both[1, n:]

    def _factors(self, dt: float) -> np.ndarray:
        """Shape (2, 1, 2): [0] τ/dt (1 − e^{−dt/τ}) (mean over dt), [1] e^{−dt/τ} (end of dt), for the
        (sum, difference) modes; cached per dt."""
        if dt != self._factors_dt:
            es, ed = math.exp(-dt / self.tau_sum), math.exp(-dt / self.tau_diff)
            mean = (self.tau_sum / dt * (1.0 - es), self.tau_diff / dt * (1.0 - ed))
            self._factors_cache = np.array([[mean], [(es, ed)]])
            self._factors_dt = dt
        return self._factors_cache

    def _modes(self, w0: np.ndarray, w_inf: np.ndarray, dt: float) -> np.ndarray:
        """Exact solution over dt of the sum and difference modes from w0 towards w_inf, both (N, 2);
        returns shape (2, N, 2): [0] the mean (right, left) speeds over dt, [1] those at its end.

        Column 0 of a mode array is the sum mode (ω_R + ω_L), column 1 the difference mode
        (ω_R − ω_L): a + b·(1, −1) forms both with one operation, and a·(1, −1) is exact, so these
        are the same floats as computing each mode, and the mean and the end, on its own.
        """
        pm = _PLUS_MINUS
        m0 = w0[:, :1] + w0[:, 1:] * pm  # (N, 2) sum and difference modes at the start
        m_inf = w_inf[:, :1] + w_inf[:, 1:] * pm  # ... and where they tend to
        modes = m_inf + (m0 - m_inf) * self._factors(dt)  # (2, N, 2) mean, end
        return 0.5 * (modes[..., :1] + modes[..., 1:] * pm)  # (right, left) = ((s + d)/2, (s − d)/2)


@dataclass(frozen=True)
class WheelMotor:
    """One wheel's calibrated motor model (host.calibrate), in the lab model's nominal-wheel units:
    M̄ η̇ = drive_gain · (V / v_ref) · duty − damping · ω − tau_coulomb · sgn ω (per wheel)."""

    drive_gain: float  # N·m per unit duty at v_ref
    damping: float  # N·m·s/rad
    tau_coulomb: float  # N·m
    v_ref: float  # V, the battery voltage drive_gain was identified at


@dataclass(frozen=True)
class WheelParams:
    """A robot's two calibrated wheels (the healthy-motor twin's per-robot parameters)."""

    right: WheelMotor
    left: WheelMotor


class PerWheelMotorTwin(HealthyMotorTwin):
    """The healthy-motor twin with its own motor model per robot and wheel (a calibration).

    Rows whose WheelParams are None are the nominal motor.  With different damping on the two
    wheels the sum and difference modes no longer decouple, so each robot's 2×2 linear system
    η̇ = A η + M̄⁻¹ f, A = −M̄⁻¹ diag(D_R, D_L), is solved exactly over the tick from the block
    exponential expm([[A, I, 0], [0, 0, I], [0, 0, 0]] dt), cached per dt: its blocks give
    e^{A dt}, ∫₀^dt e^{As} ds and ∫₀^dt ∫₀^s e^{Aσ} dσ ds, hence the end and mean speeds.  The friction
    sign, static friction and speed clip are :class:`HealthyMotorTwin`'s.  Used only when a
    calibration is given: without one the controller builds the plain twin (bit-exact nominal).
    """

    def __init__(self, n_robots: int, motor: MotorModelConfig, dyn: WheelDynamics,
                 wheels: list[WheelParams | None]) -> None:
        super().__init__(n_robots, motor, dyn)
        if len(wheels) != n_robots:
            raise ValueError(f"{len(wheels)} WheelParams for {n_robots} robots")
        nominal = WheelMotor(motor.drive_gain, motor.damping, motor.tau_coulomb, motor.v_supply)
        rows = [(w.right, w.left) if w is not None else (nominal, nominal) for w in wheels]
        self.wheels = wheels
        self.gain = np.array([[a.drive_gain, b.drive_gain] for a, b in rows])  # (B, 2) N·m at v_ref
        self.v_ref = np.array([[a.v_ref, b.v_ref] for a, b in rows])  # (B, 2) V
        self.tau_c = np.array([[a.tau_coulomb, b.tau_coulomb] for a, b in rows])  # (B, 2) N·m
        self.damp = np.array([[a.damping, b.damping] for a, b in rows])  # (B, 2) N·m·s/rad
        mass = np.array([[dyn.m11, dyn.m12], [dyn.m12, dyn.m11]])  # (2, 2)
        self._m_inv = np.linalg.solve(mass, np.eye(2))  # (2, 2) M̄⁻¹
        self._a = -self._m_inv[None, :, :] * self.damp[:, None, :]  # (B, 2, 2) −M̄⁻¹ diag(D)
        self._blocks: dict[float, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def _exact(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Φ, Γ1, Γ2), each (B, 2, 2): e^{A dt}, ∫₀^dt e^{As} ds, ∫₀^dt ∫₀^s e^{Aσ} dσ ds."""
        got = self._blocks.get(dt)
        if got is None:
            from scipy.linalg import expm

            n = len(self._a)
            phi, g1, g2 = np.empty((n, 2, 2)), np.empty((n, 2, 2)), np.empty((n, 2, 2))
            big = np.zeros((6, 6))
            big[0:2, 2:4] = np.eye(2)
            big[2:4, 4:6] = np.eye(2)
            for k in range(n):
                big[0:2, 0:2] = self._a[k]
                e = expm(big * dt)
                phi[k], g1[k], g2[k] = e[0:2, 0:2], e[0:2, 2:4], e[0:2, 4:6]
            if len(self._blocks) > 16:
                self._blocks.clear()
            got = self._blocks[dt] = (phi, g1, g2)
        return got

    def step_parts(self, w0: np.ndarray, wd0: np.ndarray, duty: np.ndarray, dt: float,
                   supply: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
        """:meth:`HealthyMotorTwin.step_parts` with per-robot per-wheel constants; all arrays (B, 2),
        supply (B,) V (None: the nominal v_supply)."""
        m = self.motor
        volts = np.full(len(w0), m.v_supply) if supply is None else supply
        drive = self.gain * (volts[:, None] / self.v_ref) * duty.clip(-1.0, 1.0)
        abs_drive = np.abs(drive)
        tc = self.tau_c
        moving = np.abs(w0) > 1e-9
        breaks_away = abs_drive > tc
        sgn = np.where(moving, np.sign(w0), np.sign(drive))
        force = np.where(moving | breaks_away, drive - tc * sgn, 0.0)
        phi, g1, g2 = self._exact(dt)
        u = force @ self._m_inv.T  # (B, 2) M̄⁻¹ f per row
        ud = drive @ self._m_inv.T

        def solve(w: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            end = np.einsum("bij,bj->bi", phi, w) + np.einsum("bij,bj->bi", g1, v)
            mean = (np.einsum("bij,bj->bi", g1, w) + np.einsum("bij,bj->bi", g2, v)) / dt
            return mean, end

        mean, end = solve(w0, u)
        d_mean, d_end = solve(wd0, ud)
        wmax = m.omega_max
        mean, end = mean.clip(-wmax, wmax), end.clip(-wmax, wmax)
        stuck = (abs_drive <= tc) & (end * w0 < 0.0)
        end = np.where(stuck, 0.0, end)
        return mean, end, d_mean, d_end
