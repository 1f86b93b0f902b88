"""The EKF bank's process and measurement model (docs/model.md §4), for one filter or a batch.

Filter index j: 0 fault-free (θ fixed at 1), 1 right-actuator, 2 left-actuator.
State z = (x, y, φ, θ_m), shape (4,); input η_in = (u_R, u_L) wheel speeds in rad/s, shape (2,).

    u_e = η_in with entry m multiplied by θ (no entry for the fault-free filter)
    v_e = (r/2)(u_e,R + u_e,L),  ω_e = (r/2L)(u_e,R − u_e,L)
    x⁺ = x + Ts v_e cos φ,  y⁺ = y + Ts v_e sin φ,  φ⁺ = φ + Ts ω_e,  θ⁺ = θ

Generalisation (docs/model.md §10, "apply θ to the motor's drive"): when the caller also gives the
drive-induced part d_m of η_in,m (the healthy twin's response to the duty alone, without the gear
friction), θ scales only that part, u_e,m = u_m + (θ − 1) d_m, and the θ column of F uses d_m.
Without d (d = u) this is exactly the paper's u_e,m = θ u_m.  With Coulomb friction the paper's form
biases θ̂ low by about τ_c / (damping · ω), e.g. ζ̂ ≈ 0.41 for a true 0.40 at 6 rad/s.

    F = [[1, 0, −Ts v_e sin φ, Ts (r/2) cos φ · u_m],
         [0, 1,  Ts v_e cos φ, Ts (r/2) sin φ · u_m],
         [0, 0,  1,           ±Ts r/(2L) · u_m   ],  (+ right, − left; column 4 zero for fault-free)
         [0, 0,  0,           1                  ]]

Measurement y = (x, y, φ) (pose-only, the paper's variant) or (x, y, φ, ω_R, ω_L) when the
wheel speeds are measured too (docs/model.md §10); the wheel-speed rows are h = u_e at the end of the
interval.  The heading residual is wrapped to (−π, π].
"""

from __future__ import annotations

import math

import numpy as np

FAULT_FREE, RIGHT, LEFT = 0, 1, 2
N_FILTERS = 3
DIM_X = 4


def wrap_angle(a: float) -> float:
    """a wrapped to (−π, π]."""
    return a - 2.0 * math.pi * math.ceil((a - math.pi) / (2.0 * math.pi))


def wrap_angles(a: np.ndarray) -> np.ndarray:
    """Element-wise wrap to (−π, π]; any shape."""
    return a - 2.0 * np.pi * np.ceil((a - np.pi) / (2.0 * np.pi))


def effective_input(j: int, theta: float, u_r: float, u_l: float, d_r: float | None = None,
                    d_l: float | None = None) -> tuple[float, float]:
    """u_e for filter j: the wheel speeds the filter believes the robot turned at.

    θ scales the drive-induced part d of the filter's wheel (d = u when none is given, docs/model.md §4's
    u_e = θ u); the rest, u − d (the gear friction's share), is not affected by a LOCE.
    """
    if j == RIGHT:
        return u_r + (theta - 1.0) * (u_r if d_r is None else d_r), u_l
    if j == LEFT:
        return u_r, u_l + (theta - 1.0) * (u_l if d_l is None else d_l)
    return u_r, u_l


def _parts(u: np.ndarray) -> tuple[float, float, float | None, float | None]:
    """u is (2,) speeds, or (2, 2): row 0 speeds, row 1 their drive-induced parts."""
    if u.ndim == 2:
        return float(u[0, 0]), float(u[0, 1]), float(u[1, 0]), float(u[1, 1])
    return float(u[0]), float(u[1]), None, None


def predict_state(z: np.ndarray, j: int, u: np.ndarray, dt: float, r: float, L: float) -> np.ndarray:
    """f(z, η_in) for filter j; z shape (4,) or (4, 1), returns the same shape; u as in _parts."""
    x, y, phi, theta = (float(v) for v in z.reshape(4))
    ur, ul = effective_input(j, theta, *_parts(u))
    v = 0.5 * r * (ur + ul)
    w = r / (2.0 * L) * (ur - ul)
    out = np.array([x + dt * v * math.cos(phi), y + dt * v * math.sin(phi), phi + dt * w,
                    theta if j != FAULT_FREE else 1.0])
    return out.reshape(z.shape)


def jacobian(z: np.ndarray, j: int, u: np.ndarray, dt: float, r: float, L: float) -> np.ndarray:
    """F = ∂f/∂z at z for filter j, shape (4, 4); u as in _parts."""
    _, _, phi, theta = (float(v) for v in z.reshape(4))
    u_r, u_l, d_r, d_l = _parts(u)
    ur, ul = effective_input(j, theta, u_r, u_l, d_r, d_l)
    v = 0.5 * r * (ur + ul)
    c, s = math.cos(phi), math.sin(phi)
    F = np.eye(4)
    F[0, 2] = -dt * v * s
    F[1, 2] = dt * v * c
    if j != FAULT_FREE:
        d_m = d_r if j == RIGHT else d_l
        um = (u_r if j == RIGHT else u_l) if d_m is None else d_m
        sign = 1.0 if j == RIGHT else -1.0
        F[0, 3] = dt * 0.5 * r * c * um
        F[1, 3] = dt * 0.5 * r * s * um
        F[2, 3] = sign * dt * r / (2.0 * L) * um
    return F


def measurement_jacobian(z: np.ndarray, j: int, u_end: np.ndarray | None) -> np.ndarray:
    """H, shape (3, 4) pose-only (u_end None) or (5, 4) with the wheel speeds; u_end as in _parts."""
    if u_end is None:
        return np.eye(3, 4)
    u_r, u_l, d_r, d_l = _parts(u_end)
    H = np.zeros((5, 4))
    H[:3, :3] = np.eye(3)
    if j == RIGHT:
        H[3, 3] = u_r if d_r is None else d_r
    elif j == LEFT:
        H[4, 3] = u_l if d_l is None else d_l
    return H


def measurement(z: np.ndarray, j: int, u_end: np.ndarray | None) -> np.ndarray:
    """h(z), shape (3, 1) or (5, 1) (column, as filterpy expects); u_end as in _parts."""
    zz = z.reshape(4)
    if u_end is None:
        return zz[:3].reshape(3, 1).copy()
    ur, ul = effective_input(j, float(zz[3]), *_parts(u_end))
    return np.array([[zz[0]], [zz[1]], [zz[2]], [ur], [ul]])


def heading_residual(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a − b with the heading (row 2) wrapped to (−π, π]; columns as filterpy passes them."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    d[2] = wrap_angles(d[2])
    return d
