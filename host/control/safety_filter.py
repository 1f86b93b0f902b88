"""The collision-avoidance safety filter between the SMC's duties and the COMMANDs (docs/safety.md).

Barrier certificates for unicycles (Wang, Ames and Egerstedt, IEEE T-RO 33(3), 2017), one small QP
per robot per tick, each robot on its own information:

* robot i's own pose (x, y, φ) carried to now, its wheel speeds η_out and its θ̂ (the estimator's);
* every other robot's last :class:`~host.control.safety_board.SafetyState` on the state board
  (published one tick earlier or before; its age inflates the margin by ``max_speed`` × age).

Per tick (:meth:`SafetyFilter.step`, batched over the B robots, shapes given at each step):

1. the nominal wheel speeds η₀ the SMC's duties reach at the end of the tick (the motor model,
   θ̂-scaled: a robot with a LOCE knows it is slower);
2. the point ahead p = (x, y) + ℓ (cos φ, sin φ), whose velocity u = g_R ω_R + g_L ω_L is linear in
   the wheel speeds (full authority in the plane, unlike the axle middle);
3. per pair (i, j) the barrier h = |p_i − p_j|² − D_j², D_j = d_min + 2ℓ + max_speed·(response_time
   + min(age_j, max_age)), and robot i's share of ḣ ≥ −γ h:  2 Δᵀ u_i ≥ −w_i γ h + s_ij, with
   w_i = c_i / (c_i + c_j) by capability c = min θ̂ (1: healthy) when j cooperates, w_i = 1 when j
   is excluded, unreachable or held (a non-cooperating obstacle), and s_ij = max(0, 2 Δᵀ u_j − w_j γ h)
   the part of j's share its last observed velocity u_j does not deliver;
4. a robot whose η₀ meets every row keeps its duties untouched, bit for bit (no QP runs); the others
   get the QP of host.control.safety_qp over η in the capability envelope |ω_m| ≤ θ̂_m ·
   wheel_speed_limit, and the duty that reaches its solution in one tick (inverse motor model,
   within the duty rate limit).  A QP without a solution takes the wheel speeds that violate its
   worst row least (host.control.safety_qp.least_violation).

Order (right, left) everywhere.  The filter reads no clock: time is the sum of the dt it is given.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from host.control import safety_kernel
from host.control.batch import wheel_table
from host.control.config import MotorModelConfig, RobotModelConfig, SmcConfig, TrackerConfig
from host.control.dynamics import WheelDynamics
from host.control.motor_model import DUTY_STEPS, WheelParams
from host.control.safety_board import SafetyBoard
from host.control.safety_config import SafetyConfig
from host.control.safety_qp import SOLVE, least_violation
from host.errors import ControlError

_log = logging.getLogger(__name__)


@dataclass(slots=True)
class SafetyStep:
    """What the filter did in one tick (the run log's ``/safety`` record)."""

    modified: list[int] = field(default_factory=list)  # rows whose duties the filter changed
    infeasible: list[int] = field(default_factory=list)  # rows whose QP had no solution (least violation)
    constraints: int = 0  # barrier and arena rows handed to QPs this tick
    min_distance: float = math.inf  # m, smallest centre distance between known robots (own estimates)
    min_pair: tuple[int, int] | None = None  # rows of that pair


_KERNEL_CHECK: list[bool] = []  # the self check's answer, once per process


def _kernel_agrees() -> bool:
    """Whether the compiled screening gives the numpy filter's results on fixed inputs (a crowded
    team of 6 with weak wheels, an arena, unknown and excluded robots, 40 ticks); False (logged):
    the two drifted apart (an equation changed on one side only), the numpy filter runs."""
    if _KERNEL_CHECK:
        return _KERNEL_CHECK[0]
    _KERNEL_CHECK.append(True)  # the filters built below must not check again
    from host.control.config import RobotModelConfig, SmcConfig, TrackerConfig

    n = 6
    cfg = SafetyConfig(x_min=-0.7, y_max=0.7)
    fast = SafetyFilter(n, cfg, RobotModelConfig(), TrackerConfig(), SmcConfig())
    plain = SafetyFilter(n, cfg, RobotModelConfig(), TrackerConfig(), SmcConfig(), compiled=False)
    rng = np.random.default_rng(20171)
    ok = fast.screen is not None
    for k in range(40 if ok else 0):
        poses = np.column_stack([rng.uniform(-0.6, 0.6, (n, 2)), rng.uniform(-math.pi, math.pi, n)])
        eta, duty = rng.normal(0.0, 6.0, (n, 2)), rng.integers(-255, 256, (n, 2))
        theta = np.where(rng.random((n, 2)) < 0.2, rng.uniform(0.0, 1.0, (n, 2)), 1.0)
        active, known = rng.random(n) < 0.85, rng.random(n) < 0.9
        args = (poses, eta, theta, rng.uniform(6.5, 7.6, n), duty, active, active, known, rng.random(n) < 0.8)
        a = fast.step(*args, 0.01, 0.01 * (k + 1))
        b = plain.step(*args, 0.01, 0.01 * (k + 1))
        ra, rb = fast.last, plain.last
        if not (np.array_equal(a, b) and ra.modified == rb.modified and ra.min_pair == rb.min_pair
                and ra.min_distance == rb.min_distance and np.array_equal(fast.board.p, plain.board.p)
                and np.array_equal(fast.board.u, plain.board.u)):
            ok = False
            break
    if not ok:
        _log.warning("safety_kernel: the compiled screening differs from the numpy filter on the self "
                     "check; the numpy filter runs")
    _KERNEL_CHECK[0] = ok
    return ok


class SafetyFilter:
    """The safety filter of B robots (rows 0..B−1); see the module docstring."""

    def __init__(self, n: int, cfg: SafetyConfig, robot: RobotModelConfig, tracker: TrackerConfig,
                 smc: SmcConfig, compiled: bool = True,
                 wheels: Sequence[WheelParams | None] | None = None) -> None:
        if n < 1:
            raise ControlError(f"the safety filter needs at least one robot, got {n}")
        self.n = n
        self.cfg = cfg
        self.r = robot.r
        self.L = robot.L
        self.motor: MotorModelConfig = robot.motor
        dyn = WheelDynamics.from_config(robot)
        self.tau = dyn.m11 / robot.motor.damping  # s, one wheel's electromechanical time constant
        # a calibration (host.calibrate): every wheel its own motor model, (B, 2, 4) [robot, (right,
        # left), (gain numerator, gain denominator, damping, Coulomb)] (host.control.batch.
        # wheel_table), and its own time constant (B, 2); None: the nominal motor for every wheel
        self.wheel: np.ndarray | None = None
        self.tau_w: np.ndarray | None = None
        if wheels is not None and any(w is not None for w in wheels):
            if len(wheels) != n:
                raise ControlError(f"the safety filter has {n} robots but {len(wheels)} wheel models")
            self.wheel = wheel_table(n, robot.motor, wheels)
            self.tau_w = dyn.m11 / self.wheel[:, :, 2]
        self.wheel_limit = tracker.wheel_speed_limit  # rad/s, a healthy wheel's envelope
        self.theta_min = smc.theta_min
        self.max_step = smc.max_duty_step
        self.board = SafetyBoard(n)
        self.last_duty = np.zeros((n, 2), dtype=np.int64)  # (B, 2) the duties last sent, integers
        self._solve = SOLVE[cfg.solver]
        self.base = cfg.d_min + 2.0 * cfg.projection + cfg.max_speed * cfg.response_time  # m
        self.last = SafetyStep()
        self.qp_log: list[tuple[np.ndarray, ...]] | None = None  # a list: every QP kept (bench)
        # the screening as one C call (host.control.safety_kernel; None: the numpy filter, the plain
        # reference, screens too): compiled=False, DAFTC_SAFETY=numpy, no compiler, a failed check
        self.screen: safety_kernel.Screen | None = None
        # the compiled screening models the nominal motor only: a calibrated team screens in numpy
        lib = safety_kernel.load() if compiled and self.wheel is None else None
        if lib is not None and not _kernel_agrees():
            lib = None
        if lib is not None:
            self.screen = safety_kernel.Screen(lib, n, {
                "ell": cfg.projection, "k": self.r / 2.0, "lat": cfg.projection / self.L,
                "r2": cfg.sensing_radius ** 2, "base": self.base, "max_speed": cfg.max_speed,
                "max_age": cfg.max_age, "gamma": cfg.gamma, "wheel_limit": self.wheel_limit,
                "k_t": self.motor.k_t, "r_a": self.motor.r_a, "tau_coulomb": self.motor.tau_coulomb,
                "damping": self.motor.damping, "steps": float(DUTY_STEPS)})

    # -- the motor model -------------------------------------------------------------------------

    def _gain(self, supply: np.ndarray) -> np.ndarray:
        """(B,) torque per unit duty at the robots' battery voltages."""
        return self.motor.k_t * supply / self.motor.r_a

    def predict(self, eta: np.ndarray, duty: np.ndarray, theta: np.ndarray, supply: np.ndarray,
                dt: float) -> np.ndarray:
        """(B, 2) wheel speeds at the end of a tick of ``duty`` (B, 2) from ``eta`` (B, 2), per wheel
        M̄₁₁ η̇ = gain·θ·duty − damping·η − τ_c sgn, solved exactly (the coupling M̄₁₂ is 2 % of M̄₁₁)."""
        m = self.motor
        if self.wheel is not None:  # a calibration: every wheel's own gain, friction, time constant
            w = self.wheel
            drive = w[:, :, 0] * np.asarray(supply, dtype=float)[:, None] / w[:, :, 1] * theta * duty
            tc = w[:, :, 3]
            net = np.where(np.abs(drive) > tc, drive - tc * np.sign(drive), 0.0)
            ss = net / w[:, :, 2]
            aw = np.exp(-dt / self.tau_w)  # type: ignore[operator]
            return ss + (eta - ss) * aw
        drive = self._gain(supply)[:, None] * theta * duty
        net = np.where(np.abs(drive) > m.tau_coulomb, drive - m.tau_coulomb * np.sign(drive), 0.0)
        ss = net / m.damping
        a = math.exp(-dt / self.tau)
        return ss + (eta - ss) * a

    def duty_for(self, target: np.ndarray, eta: np.ndarray, theta: np.ndarray, supply: float,
                 dt: float, row: int | None = None) -> np.ndarray:
        """(2,) duty fractions that bring one robot's wheels from ``eta`` (2,) to ``target`` (2,) in
        one tick (the inverse of :meth:`predict`), clipped to [−1, 1]; ``row`` the robot's row, whose
        calibrated wheels are used when the filter has a calibration."""
        m = self.motor
        th = np.clip(theta, self.theta_min, 1.0)
        if self.wheel is not None and row is not None:
            w = self.wheel[row]  # (2, 4)
            a = np.exp(-dt / self.tau_w[row])  # type: ignore[index]
            ss = (target - a * eta) / (1.0 - a)
            need = w[:, 2] * ss + w[:, 3] * np.sign(ss)
            return np.clip(need / (w[:, 0] * supply / w[:, 1] * th), -1.0, 1.0)
        a = math.exp(-dt / self.tau)
        ss = (target - a * eta) / (1.0 - a)
        need = m.damping * ss + m.tau_coulomb * np.sign(ss)
        gain = self.motor.k_t * supply / m.r_a
        return np.clip(need / (gain * th), -1.0, 1.0)

    # -- the tick --------------------------------------------------------------------------------

    def step(self, poses: np.ndarray, eta: np.ndarray, theta: np.ndarray, supply: np.ndarray,
             duty: np.ndarray, active: np.ndarray, coop: np.ndarray, known: np.ndarray,
             measured: np.ndarray, dt: float, t: float) -> np.ndarray:
        """Filter one tick; returns the duties to send as integers, shape (B, 2).

        poses (B, 3) each robot's own (x, y, φ) now; eta (B, 2) its wheel speeds η_out; theta (B, 2)
        θ̂ of an isolated wheel (1 elsewhere); supply (B,) battery voltages; duty (B, 2) the SMC's
        COMMAND duties as integers −255..255; active (B,) the robot is driven this tick (its duties
        may change); coop (B,) it cooperates (a member: neither excluded, unreachable nor held);
        known (B,) it has a pose; measured (B,) its estimate had a measurement this tick.

        With the kernel (``self.screen``) the screening is one C call and the numpy filter runs only
        on a tick where some row needs a QP; without it, :meth:`step_numpy` (the same results,
        tests/controller/test_safety_kernel.py).
        """
        if self.screen is None:
            return self.step_numpy(poses, eta, theta, supply, duty, active, coop, known, measured, dt, t)
        cfg = self.cfg
        f64, c_arr = np.float64, np.ascontiguousarray
        poses = c_arr(poses, dtype=f64)
        eta, theta, supply = c_arr(eta, dtype=f64), c_arr(theta, dtype=f64), c_arr(supply, dtype=f64)
        duty_int = c_arr(duty, dtype=np.int64)
        active, known = c_arr(active, dtype=bool), c_arr(known, dtype=bool)
        out = duty_int.copy()
        rec = SafetyStep()
        self.last = rec
        board = self.board
        heading = poses[:, 2]
        screen = self.n > 1 or cfg.has_arena
        k = self.screen
        k.run((poses, np.cos(heading), np.sin(heading), eta, theta, supply, duty_int, active, known,
               board.p, board.u, board.cap, board.coop, board.known, board.t_pub, board.age),
              t, math.exp(-dt / self.tau), screen)
        if screen:
            need = k.need
            if cfg.has_arena:
                need = need | self._walls(k.p, k.gR, k.gL, k.eta0, active)[2]
            if np.count_nonzero(need):  # a QP to solve: the numpy filter's own tick (the plain reference)
                self._filter(rec, out, poses, k.p, k.gR, k.gL, eta, theta, supply, duty_int, active, dt, t)
        _, d2, a, b = k.result.tolist()
        if a >= 0:  # what _record_distance finds: the first smallest distance (rows a, b)
            rec.min_distance = math.sqrt(d2)
            rec.min_pair = (int(min(a, b)), int(max(a, b)))
        elif int(known.sum()) >= 2:  # every distance inf: argmin's answer, the first diagonal entry
            first = int(np.flatnonzero(known)[0])
            rec.min_distance, rec.min_pair = math.sqrt(d2), (first, first)
        board.publish(k.p, k.u_obs, k.cap, coop, known, measured, t)
        board.deliver(t)
        self.last_duty = np.where(active[:, None], out, 0)
        return out

    def step_numpy(self, poses: np.ndarray, eta: np.ndarray, theta: np.ndarray, supply: np.ndarray,
                   duty: np.ndarray, active: np.ndarray, coop: np.ndarray, known: np.ndarray,
                   measured: np.ndarray, dt: float, t: float) -> np.ndarray:
        """:meth:`step` in numpy throughout (the plain reference the kernel is tested against)."""
        cfg = self.cfg
        duty_int = np.asarray(duty, dtype=np.int64)
        out = duty_int.copy()
        rec = SafetyStep()
        self.last = rec
        n = self.n
        c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
        ell = cfg.projection
        p = poses[:, :2].copy()  # (B, 2) own points ahead
        p[:, 0] += ell * c
        p[:, 1] += ell * s
        k = self.r / 2.0
        lat = ell / self.L
        gR = np.empty((n, 2))  # (B, 2) ∂u/∂ω_R
        gR[:, 0] = k * (c - lat * s)
        gR[:, 1] = k * (s + lat * c)
        gL = np.empty((n, 2))  # (B, 2) ∂u/∂ω_L
        gL[:, 0] = k * (c + lat * s)
        gL[:, 1] = k * (s - lat * c)
        board = self.board
        if n > 1 or cfg.has_arena:
            self._filter(rec, out, poses, p, gR, gL, eta, theta, supply, duty_int, active, dt, t)
        self._record_distance(rec, poses, known)
        # what each robot tells the others: where it is and how it moves (measured η_out)
        u_obs = gR * eta[:, :1] + gL * eta[:, 1:]  # (B, 2)
        cap = np.minimum(theta[:, 0], theta[:, 1]).clip(0.0, 1.0)
        board.publish(p, u_obs, cap, coop, known, measured, t)
        board.deliver(t)  # visible to every robot's filter next tick (its states are a tick old then)
        self.last_duty = np.where(active[:, None], out, 0)
        return out

    def _filter(self, rec: SafetyStep, out: np.ndarray, poses: np.ndarray, p: np.ndarray, gR: np.ndarray,
                gL: np.ndarray, eta: np.ndarray, theta: np.ndarray, supply: np.ndarray,
                duty_int: np.ndarray, active: np.ndarray, dt: float, t: float) -> None:
        cfg = self.cfg
        board = self.board
        eta0 = self.predict(eta, duty_int / DUTY_STEPS, theta, supply, dt)  # (B, 2) nominal
        u0 = gR * eta0[:, :1] + gL * eta0[:, 1:]  # (B, 2) nominal point velocities
        # candidate pairs: robot i driven, j known and inside the sensing radius (sparse from here)
        dx = p[:, 0, None] - board.p[None, :, 0]  # (B, B)
        dy = p[:, 1, None] - board.p[None, :, 1]
        d2 = dx * dx + dy * dy
        cand = (d2 < cfg.sensing_radius ** 2) & board.known[None, :] & active[:, None]
        np.fill_diagonal(cand, False)
        ii, jj = np.nonzero(cand)  # (P,) pair rows
        need = np.zeros(self.n, dtype=bool)
        if len(ii):
            ex, ey, dd = dx[ii, jj], dy[ii, jj], d2[ii, jj]  # (P,)
            age = np.minimum(t - board.t_pub[jj] + board.age[jj], cfg.max_age)  # (P,) of j's state
            D = self.base + cfg.max_speed * age  # (P,) keep-out radius around j's point
            h = dd - D * D  # (P,)
            cap = np.minimum(theta[:, 0], theta[:, 1]).clip(0.0, 1.0)  # (B,) own capability
            ci, cj = cap[ii], board.cap[jj]
            tot = ci + cj
            share = np.where(tot > 0, ci / np.where(tot > 0, tot, 1.0), 0.5)
            w_i = np.where(board.coop[jj], share, 1.0)  # a non-cooperating j leaves all of it to i
            g = cfg.gamma
            uj = 2.0 * (ex * board.u[jj, 0] + ey * board.u[jj, 1])  # (P,) j's observed 2 Δᵀ u_j
            rhs = -w_i * g * h + np.maximum(0.0, uj - (1.0 - w_i) * g * h)  # (P,)
            lhs0 = 2.0 * (ex * u0[ii, 0] + ey * u0[ii, 1])  # (P,) 2 Δᵀ u_i at the nominal
            # rows no wheel speed inside the envelope can violate stay out of the QP
            lim = self.wheel_limit * theta.clip(0.0, 1.0)  # (B, 2)
            vmax = np.hypot(gR[:, 0], gR[:, 1]) * lim[:, 0] + np.hypot(gL[:, 0], gL[:, 1]) * lim[:, 1]
            vmax = np.maximum(vmax, np.hypot(u0[:, 0], u0[:, 1]))  # (B,)
            keep = rhs > -2.0 * np.sqrt(dd) * vmax[ii]
            ii, jj, ex, ey, rhs, lhs0 = ii[keep], jj[keep], ex[keep], ey[keep], rhs[keep], lhs0[keep]
            need[ii[lhs0 < rhs]] = True
        else:
            lim = self.wheel_limit * theta.clip(0.0, 1.0)
            ex = ey = rhs = lhs0 = np.zeros(0)
        walls = self._walls(p, gR, gL, eta0, active) if cfg.has_arena else None
        if walls is not None:
            need |= walls[2]
        if not need.any():
            return
        rows_of: dict[int, list[int]] = {}
        for a, i in enumerate(ii.tolist()):
            rows_of.setdefault(i, []).append(a)
        gRl, gLl = gR.tolist(), gL.tolist()
        exl, eyl, rhsl = ex.tolist(), ey.tolist(), rhs.tolist()
        slack = (lhs0 - rhs).tolist()
        hd = poses[:, 2].tolist()
        etal, thl, supl = eta.tolist(), theta.tolist(), supply.tolist()
        lastl, outl = self.last_duty.tolist(), out.tolist()
        decay = math.exp(-dt / self.tau)
        # per row, each wheel's e^(−dt/T): the nominal wheel's, or with a calibration its own (B, 2)
        decays = [(decay, decay)] * self.n if self.tau_w is None else np.exp(-dt / self.tau_w).tolist()
        for i in np.flatnonzero(need).tolist():
            (a0, a1), (b0, b1) = gRl[i], gLl[i]
            G: list[tuple[float, float]] = []
            b: list[float] = []
            worst, side = math.inf, 0.0
            for a in rows_of.get(i, ()):
                x, y = 2.0 * exl[a], 2.0 * eyl[a]
                G.append((x * a0 + y * a1, x * b0 + y * b1))
                b.append(rhsl[a])
                if slack[a] < worst:  # the most binding robot: on which side of the heading is it?
                    worst = slack[a]
                    side = math.sin(hd[i]) * exl[a] - math.cos(hd[i]) * eyl[a]  # e × (p_j − p_i)
            if walls is not None:
                G += [tuple(r) for r in walls[0][i].tolist()]  # type: ignore[misc]
                b += walls[1][i].tolist()
            rec.constraints += len(b)
            hi = lim[i]
            # swerve: aim the QP's target a little away from the most binding robot (to the right
            # when it is dead ahead), so that a robot blocked head-on slides round it instead of
            # stopping for good; the constraints, not the target, keep it safe
            turn = -cfg.swerve if side >= -1e-9 else cfg.swerve  # + turns left (ω_R up, ω_L down)
            x0 = np.clip(eta0[i] + np.array([turn, -turn]) if math.isfinite(worst) else eta0[i], -hi, hi)
            Ga, ba = np.array(G, dtype=float).reshape(-1, 2), np.array(b, dtype=float)
            if self.qp_log is not None:
                self.qp_log.append((x0.copy(), Ga, ba, -hi, hi.copy()))
            sol = self._solve(x0, Ga, ba, -hi, hi)
            if sol is None:  # boxed in, or fleeing something faster: violate the worst row least
                rec.infeasible.append(i)
                sol = least_violation(Ga, ba, -hi, hi)
            q0, q1 = self._duty_int(float(sol[0]), float(sol[1]), etal[i], thl[i], supl[i], decays[i],
                                    lastl[i], i)
            if q0 != outl[i][0] or q1 != outl[i][1]:
                out[i, 0], out[i, 1] = q0, q1
                rec.modified.append(i)

    def _duty_int(self, w0: float, w1: float, eta: list[float], theta: list[float], supply: float,
                  a: Sequence[float], last: list[int], row: int | None = None) -> tuple[int, int]:
        """:meth:`duty_for` and the duty rate limit in scalars, for one robot: the COMMAND integers
        that bring its wheels from ``eta`` to (w0, w1) in one tick; a (2,) each wheel's
        e^(−dt/T) for the tick.  With a calibration, ``row``'s own wheel models (else the nominal)."""
        m = self.motor
        ms = self.max_step
        if self.wheel is not None and row is not None:
            wr = self.wheel[row].tolist()  # [(num, den, damping, coulomb)] per wheel
            models = [(wr[j][0] * supply / wr[j][1], wr[j][2], wr[j][3], a[j]) for j in (0, 1)]
        else:
            gain = m.k_t * supply / m.r_a
            models = [(gain, m.damping, m.tau_coulomb, a[j]) for j in (0, 1)]
        res = []
        for (gain, damping, coulomb, aj), target, now, th, d in zip(
                models, (w0, w1), eta, theta, last, strict=True):
            ss = (target - aj * now) / (1.0 - aj)
            need = damping * ss + (math.copysign(coulomb, ss) if ss != 0.0 else 0.0)
            duty = need / (gain * min(max(th, self.theta_min), 1.0))
            duty = -1.0 if duty < -1.0 else 1.0 if duty > 1.0 else duty
            q = round(duty * DUTY_STEPS)
            lo, hi = max(min(0, d - ms), -DUTY_STEPS), min(max(0, d + ms), DUTY_STEPS)
            res.append(lo if q < lo else hi if q > hi else int(q))
        return res[0], res[1]

    def _limit(self, q: np.ndarray, last: np.ndarray) -> np.ndarray:
        """The duty rate limit (host.control.smc.duty_bounds): at most max_duty_step from the last
        COMMAND, braking towards 0 never limited; (2,) integers."""
        ms = self.max_step
        lo = np.maximum(np.minimum(0, last - ms), -DUTY_STEPS)
        hi = np.minimum(np.maximum(0, last + ms), DUTY_STEPS)
        return np.clip(q, lo, hi)

    def _walls(self, p: np.ndarray, gR: np.ndarray, gL: np.ndarray, eta0: np.ndarray, active: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The arena's barrier rows: G (B, m, 2) in wheel speeds, b (B, m), violated (B,) by the
        nominal.  h = the point ahead's distance to the wall moved in by ℓ and the response margin
        (so the centre stays inside);  ±u_axis ≥ −γ h."""
        cfg = self.cfg
        m = cfg.projection + cfg.max_speed * cfg.response_time
        g = cfg.gamma
        G: list[np.ndarray] = []
        b: list[np.ndarray] = []
        for axis, lo, hi in ((0, cfg.x_min, cfg.x_max), (1, cfg.y_min, cfg.y_max)):
            col = np.stack([gR[:, axis], gL[:, axis]], axis=1)  # (B, 2): u_axis = col · η
            if math.isfinite(lo):
                G.append(col)
                b.append(-g * (p[:, axis] - (lo + m)))
            if math.isfinite(hi):
                G.append(-col)
                b.append(-g * ((hi - m) - p[:, axis]))
        Ga = np.stack(G, axis=1)  # (B, m, 2)
        ba = np.stack(b, axis=1)  # (B, m)
        violated = active & (np.einsum("imk,ik->im", Ga, eta0) < ba).any(axis=1)
        return Ga, ba, violated

    def record(self, robots: Sequence[int]) -> dict[str, object]:
        """The ``/safety`` record of the last step, with robot ids for rows."""
        rec = self.last
        pair = None if rec.min_pair is None else [robots[rec.min_pair[0]], robots[rec.min_pair[1]]]
        return {"modified": [robots[i] for i in rec.modified],
                "infeasible": [robots[i] for i in rec.infeasible],
                "constraints": rec.constraints,
                "min_distance_m": rec.min_distance if math.isfinite(rec.min_distance) else None,
                "min_pair": pair, "d_min_m": self.cfg.d_min}

    @staticmethod
    def _record_distance(rec: SafetyStep, poses: np.ndarray, known: np.ndarray) -> None:
        idx = np.flatnonzero(known)
        if len(idx) < 2:
            return
        x, y = poses[idx, 0], poses[idx, 1]
        dx = x[:, None] - x[None, :]
        dy = y[:, None] - y[None, :]
        d2 = dx * dx + dy * dy
        np.fill_diagonal(d2, np.inf)
        flat = int(np.argmin(d2))
        a, b = divmod(flat, len(idx))
        rec.min_distance = math.sqrt(float(d2[a, b]))
        rec.min_pair = (int(idx[min(a, b)]), int(idx[max(a, b)]))
