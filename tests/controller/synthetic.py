"""Synthetic telemetry from the kinematic model (MODEL.md §1, §3) for estimator tests; not a test module.

The robot's wheels turn at θ_m · η_in,m exactly (the paper's LOCE model); pose, wheel speeds and the
gyro's yaw rate (with a constant bias) are measured with Gaussian noise from seeded generators (the
gyro from its own stream, so adding it left the other samples unchanged).
"""

from __future__ import annotations

import math

import numpy as np

R_WHEEL, L_HALF, DT = 0.033, 0.07, 0.01


def commanded(k: int, phase: float = 0.0) -> np.ndarray:
    """η_in at tick k: about 6-8 rad/s with slow turns, shape (2,)."""
    t = k * DT
    base = 7.0 + 1.0 * math.sin(0.3 * t + phase)
    turn = 1.5 * math.sin(0.7 * t + 2 * phase)
    return np.array([base + turn, base - turn])


def run_synthetic(n_ticks: int, seed: int, fault: tuple[int, float, int] | None = None,
                  drop: np.ndarray | None = None, n_robots: int = 1,
                  sd_pose: tuple[float, float] = (0.005, 0.01), sd_wheel: float = 0.05,
                  sd_gyro: float = 0.001, gyro_bias: float = 0.004):
    """Yield per tick (u (B, 2), y (B, 6), measured (B,)) for B robots; fault = (wheel 0/1, θ, start tick)
    applies to robot 0 only; y = (x, y, φ, ω_R, ω_L, g_z), g_z = ω + gyro_bias + noise."""
    rng = np.random.default_rng(seed)
    rng_gyro = np.random.default_rng([seed, 6])
    pose = np.zeros((n_robots, 3))
    pose[:, 1] = np.arange(n_robots) * 0.5
    for k in range(n_ticks):
        u = np.stack([commanded(k, 0.4 * i) for i in range(n_robots)])
        actual = u.copy()
        if fault is not None and k >= fault[2]:
            actual[0, fault[0]] *= fault[1]
        v = R_WHEEL / 2 * (actual[:, 0] + actual[:, 1])
        w = R_WHEEL / (2 * L_HALF) * (actual[:, 0] - actual[:, 1])
        pose[:, 0] += DT * v * np.cos(pose[:, 2])
        pose[:, 1] += DT * v * np.sin(pose[:, 2])
        pose[:, 2] += DT * w
        noise = rng.standard_normal((n_robots, 5))
        y = np.empty((n_robots, 6))
        y[:, :2] = pose[:, :2] + sd_pose[0] * noise[:, :2]
        y[:, 2] = np.remainder(pose[:, 2] + sd_pose[1] * noise[:, 2] + np.pi, 2 * np.pi) - np.pi
        y[:, 3:5] = actual + sd_wheel * noise[:, 3:]
        y[:, 5] = w + gyro_bias + sd_gyro * rng_gyro.standard_normal(n_robots)
        measured = np.ones(n_robots, dtype=bool) if drop is None else ~drop[:, k]
        yield u, y, measured
