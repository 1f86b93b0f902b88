"""HealthyMotorTwin computes both modes, and both responses, in packed array operations: the floats
must be exactly those of the plain mode-by-mode formulas (bit for bit, signed zeros included)."""

from __future__ import annotations

import math

import numpy as np

from host.control.config import RobotModelConfig
from host.control.dynamics import WheelDynamics
from host.control.motor_model import HealthyMotorTwin

CFG = RobotModelConfig()


def plain_modes(twin: HealthyMotorTwin, w0: np.ndarray, w_inf: np.ndarray, dt: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """The sum and difference modes one at a time, column by column (the reference arithmetic)."""
    s0, d0 = w0[:, 0] + w0[:, 1], w0[:, 0] - w0[:, 1]
    s_inf, d_inf = w_inf[:, 0] + w_inf[:, 1], w_inf[:, 0] - w_inf[:, 1]
    es, ed = math.exp(-dt / twin.tau_sum), math.exp(-dt / twin.tau_diff)
    fs, fd = twin.tau_sum / dt * (1.0 - es), twin.tau_diff / dt * (1.0 - ed)
    s_end, d_end = s_inf + (s0 - s_inf) * es, d_inf + (d0 - d_inf) * ed
    s_mean, d_mean = s_inf + (s0 - s_inf) * fs, d_inf + (d0 - d_inf) * fd
    end = np.stack([0.5 * (s_end + d_end), 0.5 * (s_end - d_end)], axis=1)
    mean = np.stack([0.5 * (s_mean + d_mean), 0.5 * (s_mean - d_mean)], axis=1)
    return mean, end


def plain_step_parts(twin: HealthyMotorTwin, w0: np.ndarray, wd0: np.ndarray, duty: np.ndarray, dt: float,
                     supply: np.ndarray) -> tuple[np.ndarray, ...]:
    m = twin.motor
    drive = (m.k_t / m.r_a) * supply[:, None] * np.clip(duty, -1.0, 1.0)
    moving = np.abs(w0) > 1e-9
    sgn = np.where(moving, np.sign(w0), np.sign(drive) * (np.abs(drive) > m.tau_coulomb))
    force = np.where(moving | (np.abs(drive) > m.tau_coulomb), drive - m.tau_coulomb * sgn, 0.0)
    mean, end = plain_modes(twin, w0, force / m.damping, dt)
    d_mean, d_end = plain_modes(twin, wd0, drive / m.damping, dt)
    end = np.clip(end, -m.omega_max, m.omega_max)
    mean = np.clip(mean, -m.omega_max, m.omega_max)
    stuck = (np.abs(drive) <= m.tau_coulomb) & (end * w0 < 0.0)
    return mean, np.where(stuck, 0.0, end), d_mean, d_end


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and np.array_equal(np.ascontiguousarray(a).view(np.int64),
                                                 np.ascontiguousarray(b).view(np.int64))


def test_packed_twin_is_bit_identical_to_the_plain_formulas() -> None:
    rng = np.random.default_rng(7)
    special = np.array([0.0, -0.0, 1e-10, -1e-10, 1.0, -1.0, 12.0, -12.0])
    for n in (1, 4, 64):
        twin = HealthyMotorTwin(n, CFG.motor, WheelDynamics.from_config(CFG))
        for trial in range(50):
            w0 = rng.normal(0.0, 4.0, (n, 2))
            wd0 = rng.normal(0.0, 4.0, (n, 2))
            duty = rng.uniform(-1.3, 1.3, (n, 2))
            if trial % 3 == 0:  # signed zeros, tiny speeds, the clip bounds
                w0 = rng.choice(special, (n, 2))
                wd0 = rng.choice(special, (n, 2))
                duty = rng.choice(np.array([0.0, -0.0, 1.0, -1.0, 0.001, -0.001]), (n, 2))
            supply = rng.uniform(5.0, 7.0, n)
            dt = (0.01, 0.013, 0.002)[trial % 3]
            got = twin.step_parts(w0, wd0, duty, dt, supply)
            want = plain_step_parts(twin, w0, wd0, duty, dt, supply)
            assert all(same_bits(g, w) for g, w in zip(got, want, strict=True)), (n, trial)
