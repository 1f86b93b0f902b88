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

import numpy as np

from host.control.config import MotorModelConfig
from host.control.dynamics import WheelDynamics

DUTY_STEPS = 255  # COMMAND.duty_* is an integer in −255..255
_PLUS_MINUS = np.array([1.0, -1.0])  # (2,) forms (a + b, a − b) as a + b·(1, −1)


def duty_for_torque(tau: float, omega: float, motor: MotorModelConfig, theta: float = 1.0,
                    direction_hint: float = 0.0, supply: float | None = None) -> float:
    """Duty in [−1, 1] giving net wheel torque tau at wheel speed omega with effectiveness theta.

    The Coulomb friction sign is sgn(omega), or sgn(direction_hint) when the wheel is at rest;
    supply is the measured battery voltage (None: the nominal v_supply).
    """
    sgn = math.copysign(1.0, omega) if omega != 0.0 else (
        math.copysign(1.0, direction_hint) if direction_hint != 0.0 else 0.0)
    needed = tau + motor.damping * omega + motor.tau_coulomb * sgn
    gain = motor.drive_gain if supply is None else motor.k_t * supply / motor.r_a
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
