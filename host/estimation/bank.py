"""Banks of three EKFs per robot (fault-free, right actuator, left actuator), for B robots at once.

Two interchangeable backends with one interface (:class:`EkfBank`):

* :class:`FilterpyBank` - one filterpy 2.0.0 ``ExtendedKalmanFilter`` object per filter (3B objects),
  with ``predict_x`` overridden by the nonlinear model, ``F`` set before ``predict()`` and the
  heading wrap passed as ``residual=``.  The reference implementation.
* :class:`BatchedBank` - the same equations on stacked numpy arrays, shape (B, 3, ...), so a tick
  costs a few dozen numpy calls whatever B is.  Its update processes the measurement one scalar
  component at a time (exact here: R diagonal, h linear in z), which avoids batched LAPACK calls on
  tiny matrices; it is checked against :class:`FilterpyBank` to 1e-9 over long runs
  (tests/controller/test_bank_equivalence.py).

In both, after each update a fault filter's θ is projected onto [theta_min, theta_max] (EkfConfig):
a loss of effectiveness cannot make a wheel faster, and without the bound the right filter explains
a left fault by θ_R > 1 for the first few samples and wins isolation.  The batched backend is the
default (EstimatorConfig.backend); "filterpy" stays selectable.

Row i of every array belongs to robot i and depends only on robot i's inputs: batching is a memory
layout, not communication between robots.

Shapes: B robots, 3 filters, state 4 (x, y, φ, θ), measurement M = 3 (pose) or 5 (pose + wheels).
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from host.errors import EstimatorError
from host.estimation import process_model as pm
from host.estimation.config import EkfConfig

_LOG_2PI = math.log(2.0 * math.pi)
_PLUS_MINUS = np.array([1.0, -1.0])  # (2,) forms (a + b, a − b) as a + b·(1, −1), exactly


def measurement_noise(cfg: EkfConfig) -> np.ndarray:
    """R, shape (M, M)."""
    diag = [cfg.r_xy, cfg.r_xy, cfg.r_phi]
    if cfg.measure_wheel_speeds:
        diag += [cfg.r_wheel, cfg.r_wheel]
    return np.diag(diag)


def process_noise(cfg: EkfConfig, dt: float) -> np.ndarray:
    """Q per filter for a step of dt seconds, shape (3, 4, 4); θ noise is zero for the fault-free filter."""
    scale = dt / cfg.nominal_dt
    q = np.zeros((pm.N_FILTERS, 4, 4))
    for j in range(pm.N_FILTERS):
        q[j, 0, 0] = q[j, 1, 1] = q[j, 2, 2] = cfg.q_pose * scale
        q[j, 3, 3] = cfg.q_theta * scale if j != pm.FAULT_FREE else 0.0
    return q


def initial_covariance(cfg: EkfConfig) -> np.ndarray:
    """P0 per filter, shape (3, 4, 4); θ variance zero for the fault-free filter."""
    p = np.zeros((pm.N_FILTERS, 4, 4))
    for j in range(pm.N_FILTERS):
        p[j, 0, 0] = p[j, 1, 1] = cfg.r_xy * cfg.p0_pose_scale
        p[j, 2, 2] = cfg.r_phi * cfg.p0_pose_scale
        p[j, 3, 3] = cfg.p0_theta if j != pm.FAULT_FREE else 0.0
    return p


def gaussian_loglik(y: np.ndarray, S: np.ndarray) -> np.ndarray:
    """log N(y; 0, S) over leading axes: y shape (..., M), S shape (..., M, M) -> shape (...)."""
    m = y.shape[-1]
    sol = np.linalg.solve(S, y[..., None])[..., 0]
    maha = np.einsum("...i,...i->...", y, sol)
    _, logdet = np.linalg.slogdet(S)
    return -0.5 * (maha + logdet + m * _LOG_2PI)


class EkfBank(Protocol):
    """What the estimator needs from a bank backend (B robots × 3 filters)."""

    n_robots: int

    def initialise(self, robot: int, pose: np.ndarray) -> None:
        """Start robot's three filters at pose (shape (3,)), θ = 1, P = P0."""

    def predict(self, u_mean: np.ndarray, dt: float, rows: np.ndarray, d_mean: np.ndarray | None = None
                ) -> None:
        """Predict the robots in rows (int indices, shape (k,)) with mean wheel inputs u_mean (B, 2)
        and their drive-induced parts d_mean (B, 2) (None: d = u, the paper's model)."""

    def update(self, y: np.ndarray, u_end: np.ndarray, rows: np.ndarray, d_end: np.ndarray | None = None
               ) -> np.ndarray:
        """Update rows with y (B, M) (u_end, d_end (B, 2) for the wheel rows); returns log-likelihoods
        (k, 3)."""

    def states(self) -> np.ndarray:
        """Posterior states, shape (B, 3, 4)."""

    def covariances(self) -> np.ndarray:
        """Posterior covariances, shape (B, 3, 4, 4)."""


class ActuatorEkf(ExtendedKalmanFilter):
    """One filter of the bank on filterpy: ``predict_x`` is docs/model.md §4's nonlinear model."""

    def __init__(self, j: int, r: float, L: float, cfg: EkfConfig) -> None:
        super().__init__(dim_x=4, dim_z=5 if cfg.measure_wheel_speeds else 3)
        self.j = j
        self.r = r
        self.L = L
        self.dt = cfg.nominal_dt
        self.R = measurement_noise(cfg)
        self.theta_bounds = (cfg.theta_min, cfg.theta_max)

    def predict_x(self, u: np.ndarray = 0) -> None:  # type: ignore[override]
        self.x = pm.predict_state(self.x, self.j, u, self.dt, self.r, self.L)

    def step_predict(self, u: np.ndarray, dt: float, Q: np.ndarray) -> None:
        """Set dt, F (at the prior state) and Q, then filterpy's predict()."""
        self.dt = dt
        self.F = pm.jacobian(self.x, self.j, u, dt, self.r, self.L)
        self.Q = Q
        self.predict(u=u)

    def step_update(self, y: np.ndarray, u_end: np.ndarray | None) -> float:
        """filterpy's update() with the heading-wrapping residual; returns log N(innovation; 0, S)."""
        self.update(y.reshape(-1, 1), HJacobian=pm.measurement_jacobian, Hx=pm.measurement,
                    args=(self.j, u_end), hx_args=(self.j, u_end), residual=pm.heading_residual)
        self.x[2, 0] = pm.wrap_angle(float(self.x[2, 0]))
        if self.j != pm.FAULT_FREE:
            self.x[3, 0] = min(max(float(self.x[3, 0]), self.theta_bounds[0]), self.theta_bounds[1])
        return float(gaussian_loglik(self.y.reshape(-1), self.S))


class FilterpyBank:
    """3B filterpy objects; the reference backend (and the benchmark's naive baseline)."""

    def __init__(self, n_robots: int, cfg: EkfConfig, r: float, L: float) -> None:
        self.n_robots = n_robots
        self.cfg = cfg
        self._p0 = initial_covariance(cfg)
        self._q_cache: tuple[float, np.ndarray] = (cfg.nominal_dt, process_noise(cfg, cfg.nominal_dt))
        self.filters = [[ActuatorEkf(j, r, L, cfg) for j in range(pm.N_FILTERS)] for _ in range(n_robots)]
        for i in range(n_robots):
            self.initialise(i, np.zeros(3))

    def _q(self, dt: float) -> np.ndarray:
        if dt != self._q_cache[0]:
            self._q_cache = (dt, process_noise(self.cfg, dt))
        return self._q_cache[1]

    def initialise(self, robot: int, pose: np.ndarray) -> None:
        for j, f in enumerate(self.filters[robot]):
            f.x = np.array([[pose[0]], [pose[1]], [pm.wrap_angle(float(pose[2]))], [1.0]])
            f.P = self._p0[j].copy()

    def predict(self, u_mean: np.ndarray, dt: float, rows: np.ndarray, d_mean: np.ndarray | None = None
                ) -> None:
        q = self._q(dt)
        for i in rows:
            u = u_mean[i] if d_mean is None else np.stack([u_mean[i], d_mean[i]])  # (2,) or (2, 2)
            for j, f in enumerate(self.filters[i]):
                f.step_predict(u, dt, q[j])

    def update(self, y: np.ndarray, u_end: np.ndarray, rows: np.ndarray, d_end: np.ndarray | None = None
               ) -> np.ndarray:
        out = np.empty((len(rows), pm.N_FILTERS))
        wheels = self.cfg.measure_wheel_speeds
        for k, i in enumerate(rows):
            u = None if not wheels else u_end[i] if d_end is None else np.stack([u_end[i], d_end[i]])
            for j, f in enumerate(self.filters[i]):
                out[k, j] = f.step_update(y[i], u)
        return out

    def states(self) -> np.ndarray:
        return np.array([[f.x.reshape(4) for f in row] for row in self.filters])

    def covariances(self) -> np.ndarray:
        return np.array([[f.P for f in row] for row in self.filters])


class BatchedBank:
    """The bank for all robots as arrays: X shape (B, 3, 4), P shape (B, 3, 4, 4)."""

    def __init__(self, n_robots: int, cfg: EkfConfig, r: float, L: float) -> None:
        self.n_robots = n_robots
        self.cfg = cfg
        self.r = r
        self.L = L
        self.X = np.zeros((n_robots, pm.N_FILTERS, 4))
        self.X[:, :, 3] = 1.0
        self.P = np.broadcast_to(initial_covariance(cfg), (n_robots, pm.N_FILTERS, 4, 4)).copy()
        self.R = measurement_noise(cfg)
        self._p0 = initial_covariance(cfg)
        self._q_cache: tuple[float, np.ndarray] = (cfg.nominal_dt, process_noise(cfg, cfg.nominal_dt))
        self._r_diag = tuple(float(v) for v in np.diag(self.R))  # R's diagonal as Python floats, (M,)
        # masks selecting which filter scales which wheel: shape (3,)
        self._on_r = np.array([0.0, 1.0, 0.0])
        self._on_l = np.array([0.0, 0.0, 1.0])
        self._on = np.stack([self._on_r, self._on_l], axis=1)  # (3, 2): filter j scales wheel w
        self._vw_gain = np.array([0.5 * r, r / (2.0 * L)])  # (2,) (v, ω) per (u_R + u_L, u_R − u_L)
        self._sign = self._on_r - self._on_l  # (3,) +1 right filter, −1 left filter, 0 fault-free
        self._turn_cache: tuple[float, np.ndarray] = (math.nan, self._sign)  # (dt, sign·dt·r/(2L))
        self._f_cache: dict[int, np.ndarray] = {}  # k -> F buffer (k, 3, 4, 4); see _jacobian_buffer

    def _q(self, dt: float) -> np.ndarray:
        if dt != self._q_cache[0]:
            self._q_cache = (dt, process_noise(self.cfg, dt))
        return self._q_cache[1]

    def initialise(self, robot: int, pose: np.ndarray) -> None:
        self.X[robot, :, :3] = (pose[0], pose[1], pm.wrap_angle(float(pose[2])))
        self.X[robot, :, 3] = 1.0
        self.P[robot] = self._p0

    def _turn(self, dt: float) -> np.ndarray:
        """sign·dt·r/(2L) per filter, shape (3,): ∂φ⁺/∂θ per unit drive; cached per dt."""
        if dt != self._turn_cache[0]:
            self._turn_cache = (dt, self._sign * dt * self.r / (2.0 * self.L))
        return self._turn_cache[1]

    def _jacobian_buffer(self, k: int) -> np.ndarray:
        """F for k robots, shape (k, 3, 4, 4), reused every tick: the unit diagonal and the zeros are
        set once; predict() overwrites the five state-dependent entries (0,2), (1,2), (0,3), (1,3),
        (2,3) of every filter on every call."""
        F = self._f_cache.get(k)
        if F is None:
            F = np.zeros((k, pm.N_FILTERS, 4, 4))
            F[..., 0, 0] = F[..., 1, 1] = F[..., 2, 2] = F[..., 3, 3] = 1.0
            self._f_cache[k] = F
        return F

    def _effective(self, theta: np.ndarray, u: np.ndarray, d: np.ndarray) -> np.ndarray:
        """u_e per filter: theta (k, 3), u and its drive part d (k, 2) -> (k, 3, 2) (right, left)."""
        return u[:, None, :] + (theta - 1.0)[:, :, None] * self._on * d[:, None, :]

    def predict(self, u_mean: np.ndarray, dt: float, rows: np.ndarray, d_mean: np.ndarray | None = None
                ) -> None:
        if len(rows) == 0:
            return
        full = len(rows) == self.n_robots  # all rows: work on the arrays themselves, no gather
        X = self.X if full else self.X[rows]  # (k, 3, 4)
        P = self.P if full else self.P[rows]  # (k, 3, 4, 4)
        u = u_mean if full else u_mean[rows]  # (k, 2)
        d = u if d_mean is None else d_mean if full else d_mean[rows]  # (k, 2)
        phi = X[:, :, 2]
        theta = X[:, :, 3]
        ue = self._effective(theta, u, d)  # (k, 3, 2)
        # [..., 0] = v = (r/2)(u_R + u_L), [..., 1] = ω = (r/2L)(u_R − u_L), one operation each
        vw = (ue[..., :1] + ue[..., 1:] * _PLUS_MINUS) * self._vw_gain
        c, s = np.cos(phi), np.sin(phi)
        moved = dt * vw  # (k, 3, 2): distance driven, angle turned
        step = moved[..., 0]
        dx, dy = step * c, step * s
        F = self._jacobian_buffer(len(rows))
        F[..., 0, 2] = -dy  # −dt v sin φ ((−a)·b = −(a·b) exactly)
        F[..., 1, 2] = dx
        owned = d[:, None, :] * self._on  # (k, 3, 2): drive parts, masked to the filter's wheel
        um = owned[..., 0] + owned[..., 1]  # (k, 3): drive part of the filter's wheel
        F[..., 0, 3] = dt * 0.5 * self.r * c * um
        F[..., 1, 3] = dt * 0.5 * self.r * s * um
        F[..., 2, 3] = self._turn(dt) * um
        Xn = X.copy()
        Xn[:, :, 0] = X[:, :, 0] + dx
        Xn[:, :, 1] = X[:, :, 1] + dy
        Xn[:, :, 2] = phi + moved[..., 1]
        Xn[:, 0, 3] = 1.0
        Pn = F @ P @ F.swapaxes(-1, -2) + self._q(dt)
        if full:
            self.X, self.P = Xn, Pn
        else:
            self.X[rows] = Xn
            self.P[rows] = Pn

    def update(self, y: np.ndarray, u_end: np.ndarray, rows: np.ndarray, d_end: np.ndarray | None = None
               ) -> np.ndarray:
        """Measurement update of rows; returns log N(innovation; 0, S) per filter, shape (k, 3).

        Processes the M measurement components one scalar at a time.  R is diagonal and h is linear
        in z (pose rows pick x, y, φ; a wheel row is c·θ + offset with c = d_m, the drive part of
        u_m, for the filter that owns wheel m and 0 otherwise), so this is exactly the joint update,
        and the sum of the scalar log-likelihoods is exactly the joint one (chain rule), without any
        batched LAPACK call.
        """
        if len(rows) == 0:
            return np.empty((0, pm.N_FILTERS))
        full = len(rows) == self.n_robots  # all rows: no gather
        X = (self.X if full else self.X[rows]).copy()  # (k, 3, 4)
        P = (self.P if full else self.P[rows]).copy()  # (k, 3, 4, 4)
        yy = y if full else y[rows]  # (k, M)
        r_diag = self._r_diag
        # each scalar row's innovation and its variance S, kept for the log-likelihoods below
        innovs = np.empty((len(r_diag), *X.shape[:2]))  # (M, k, 3)
        variances = np.empty(innovs.shape)  # (M, k, 3)
        for i in range(3):  # pose components: h = e_i
            S = np.add(P[..., i, i], r_diag[i], out=variances[i])  # (k, 3)
            innov = np.subtract(yy[:, i : i + 1], X[..., i], out=innovs[i])  # (k, 3)
            if i == 2:
                innovs[2] = innov = pm.wrap_angles(innov)
            K = P[..., :, i] / S[..., None]  # (k, 3, 4)
            X += K * innov[..., None]
            P -= K[..., :, None] * P[..., i : i + 1, :]
        if self.cfg.measure_wheel_speeds:
            ue = u_end if full else u_end[rows]  # (k, 2)
            de = ue if d_end is None else d_end if full else d_end[rows]  # (k, 2)
            for w, owner in ((0, self._on_r), (1, self._on_l)):
                c = de[:, w : w + 1] * owner  # (k, 3): coefficient of θ in this row
                offset = ue[:, w : w + 1] - c  # (k, 3): the state-free part
                S = np.add(c * c * P[..., 3, 3], r_diag[3 + w], out=variances[3 + w])
                innov = np.subtract(yy[:, 3 + w : 4 + w], c * X[..., 3] + offset, out=innovs[3 + w])
                K = P[..., :, 3] * (c / S)[..., None]  # (k, 3, 4)
                X += K * innov[..., None]
                P -= K[..., :, None] * (c[..., None] * P[..., 3, :])[..., None, :]
        # log N(innovation; 0, S) of every row at once (element by element: the same floats as row
        # by row), then summed in row order
        terms = 0.5 * (innovs * innovs / variances + np.log(variances) + _LOG_2PI)  # (M, k, 3)
        loglik = np.zeros(X.shape[:2])  # (k, 3)
        for term in terms:
            loglik -= term
        X[..., 2] = pm.wrap_angles(X[..., 2])
        X[:, 1:, 3] = X[:, 1:, 3].clip(self.cfg.theta_min, self.cfg.theta_max)
        P = 0.5 * (P + P.swapaxes(-1, -2))  # keep it exactly symmetric
        if full:
            self.X, self.P = X, P
        else:
            self.X[rows] = X
            self.P[rows] = P
        return loglik

    def states(self) -> np.ndarray:
        return self.X

    def covariances(self) -> np.ndarray:
        return self.P


def make_bank(backend: str, n_robots: int, cfg: EkfConfig, r: float, L: float) -> EkfBank:
    """The backend named in EstimatorConfig.backend."""
    if backend == "batched":
        return BatchedBank(n_robots, cfg, r, L)
    if backend == "filterpy":
        return FilterpyBank(n_robots, cfg, r, L)
    raise EstimatorError(f"unknown estimator backend {backend!r}")
