"""The fault estimator's per-tick step compiled: :class:`StepKernel`, FaultEstimator.step as one C call.

``est_kernel.c`` holds the same operations as the numpy reference in host/estimation/estimator.py
(``FaultEstimator.step`` and what it calls: the bank, ``_unknown_input``, ``NoiseAdapter.observe``'s
tracking phase, ``update_probabilities`` / ``apply_floor``, ``_decide``, ``_zeta``, ``mix``), in the
same order of double operations, so both give the same floats bit for bit
(tests/controller/test_est_kernel.py runs the paper's mission both ways and compares every tick).
It is linked with ``bank_kernel.c`` into one library, and also carries :func:`input_variance` and
:func:`predict_pose` (the controller's two other per-tick numpy helpers of this package).

Why hand-written C: a tick of a small team costs numpy's fixed cost per call (~1 µs) times the few
hundred calls the estimator makes on (B, 3, ...) arrays of a few dozen numbers; no packaged library
runs a batched 3-hypothesis EKF bank step with its hypothesis test on such tiny matrices at µs cost
(numba would do it, at a ~1 s JIT start-up per process and a 40 MB dependency; a C compiler is
already needed for host/estimation/bank_kernel.c).

The estimator falls back to its numpy reference (the same results, slower):

* without a compiler, when the build fails, or with ``DAFTC_ESTIMATOR=numpy`` in the environment;
* when :func:`self_check` finds the kernel disagreeing with the reference on fixed pseudo-random
  inputs for the configuration in use (an equation changed in the Python and not here: a warning
  is logged, and the reference runs);
* on the ticks the kernel does not cover: a robot's first measurement (its filters start), and
  while the noise adapter's start-up window is still open (its median-of-segments estimate stays
  numpy); the bank must be the compiled one (``DAFTC_BANK=numpy`` or the filterpy backend: numpy).

Calls pass one int64 table of addresses (the ``SLOTS`` below, in est_kernel.c's ``T_*`` order) and
one float64 table of scalars (``PARAMS``, the ``P_*`` order); the table is built once per estimator,
per tick only the inputs' addresses are written.  Built like bank_kernel (host.ckernel: the host's
``cc``, flags without fused multiply-adds or fast-math, a per-user cache named by a hash of the
sources and flags, written atomically).
"""

from __future__ import annotations

import ctypes
import logging
import os
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from host import ckernel
from host.ckernel import addr as _addr
from host.estimation import bank_kernel

if TYPE_CHECKING:
    from host.estimation.estimator import FaultEstimator

SOURCE = Path(__file__).with_name("est_kernel.c")
FLAGS = bank_kernel.FLAGS
ENV = "DAFTC_ESTIMATOR"  # "numpy": never load the kernel

#: est_kernel.c's table slots (enum T_*), in order
SLOTS = (
    "y", "meas", "u_mean", "d_mean", "u_wheel", "d_wheel", "u_gyro", "d_gyro", "r_input", "q",
    "pose", "pose_cov", "sigma_out", "theta_out", "zeta_out",
    "X", "P", "bank_params", "bank_innov", "bank_var", "bank_hph", "bank_loglik",
    "off", "initialised", "gap_count", "measured", "sigma", "detect_run", "iso_candidate", "iso_run",
    "isolated", "clear_run", "severe_run", "settle_left", "zeta_hold", "input_sigma", "input_tau", "r",
    "r_used", "innovation", "innovation_var", "nis", "dof",
    "frozen", "n_nis", "n_invalid", "n_gated", "n_samples", "n_seen", "n_lo", "n_hi",
    "n_startup_done",
    "ybuf", "rin_eff", "r_now", "rows", "run_rows", "work", "ref", "fixed",
)
#: est_kernel.c's scalar parameters (enum P_*), in order
PARAMS = (
    "n", "dt", "rho", "floor", "detect_p", "min_zeta", "detect_samples", "isolate_p",
    "isolate_samples", "recover_samples", "theta_var", "settle_samples", "severe_threshold",
    "severe_samples", "has_noise", "gate_c", "kappa", "lam", "rin_mode", "bank_r", "bank_l",
)
_S = {name: i for i, name in enumerate(SLOTS)}
_P = {name: i for i, name in enumerate(PARAMS)}

_log = logging.getLogger(__name__)
_loaded: ctypes.CDLL | None = None
_tried = False
_ptr = ctypes.c_void_p
_long = ctypes.c_long
_dbl = ctypes.c_double


def wanted() -> bool:
    """Whether the environment allows the compiled step (``DAFTC_ESTIMATOR`` is not ``numpy``)."""
    return os.environ.get(ENV, "").lower() != "numpy"


def build(target_dir: Path | None = None, compiler: str | None = None) -> Path | None:
    """The shared library of est_kernel.c and bank_kernel.c, built if missing (None: no compiler or a
    failed build)."""
    return ckernel.build("est_kernel", (bank_kernel.SOURCE, SOURCE), FLAGS, target_dir, compiler)


def _bind(lib: ctypes.CDLL) -> bool:
    for name, args in (("daftc_bank_predict", (_long, _long, _ptr, _ptr, _ptr, _ptr, _ptr, _dbl, _ptr,
                                               _dbl, _dbl, ctypes.c_int)),
                       ("daftc_bank_update", (_long, _long) + (_ptr,) * 14),
                       ("daftc_est_step", (_ptr, _ptr)),
                       ("daftc_input_variance", (_long, _ptr, _ptr, _dbl, _ptr, _ptr, _dbl, _ptr, _long,
                                                 _long, _ptr, _ptr, _ptr)),
                       ("daftc_predict_pose", (_long, _ptr, _ptr, _long, _ptr, _ptr, _ptr, _dbl, _dbl,
                                               _ptr)),
                       ("daftc_twin_step", (_long, _ptr, _ptr, _ptr, _ptr, _ptr, _ptr, _ptr))):
        fn = getattr(lib, name)
        fn.argtypes = args
        fn.restype = None
    lib.daftc_est_step.restype = _long
    lib.daftc_est_layout.argtypes = ()
    lib.daftc_est_layout.restype = _long
    if lib.daftc_est_layout() != len(SLOTS) * 1000 + len(PARAMS):
        _log.warning("host/estimation/est_kernel.c's tables do not match est_kernel.py: numpy estimator")
        return False
    return True


def load() -> ctypes.CDLL | None:
    """The kernel library (built on first use), or None: the estimator runs its numpy reference."""
    global _loaded, _tried
    if _tried:
        return _loaded
    _tried = True
    if not wanted() or bank_kernel.load() is None:
        return None
    path = build()
    if path is None:
        return None
    lib = ckernel.open_library(path, _bind)
    if lib is None:
        return None
    _loaded = lib
    return lib


def _c(a: np.ndarray) -> np.ndarray:
    if a.dtype == np.float64 and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(a, dtype=np.float64)


class StepKernel:
    """The compiled step bound to one FaultEstimator's arrays (built by :func:`make_step_kernel`).

    It writes the estimator's state arrays in place (the reference path does too), so the table of
    their addresses is built once; :meth:`step` checks that the bank's X and P and the R array are
    still the bound ones (rebinding if something replaced them)."""

    def __init__(self, est: FaultEstimator, lib: ctypes.CDLL) -> None:
        self.est = est
        self.lib = lib
        self._step = lib.daftc_est_step
        n = est.n
        self.tab = np.zeros(len(SLOTS), dtype=np.int64)
        self.par = np.zeros(len(PARAMS))
        self._keep: dict[str, np.ndarray] = {}  # arrays the table points to (kept alive)
        cfg = est.cfg
        h, sev = cfg.hypothesis, cfg.severity
        p = self.par
        for name, value in (("n", n), ("rho", est.rho), ("floor", h.probability_floor),
                            ("detect_p", h.detect_probability), ("min_zeta", h.min_zeta),
                            ("detect_samples", h.detect_samples), ("isolate_p", h.isolate_probability),
                            ("isolate_samples", h.isolate_samples), ("recover_samples", h.recover_samples),
                            ("theta_var", cfg.ekf.p_theta_on_isolation),
                            ("settle_samples", cfg.ekf.p_theta_settle_samples),
                            ("severe_threshold", sev.severe_threshold),
                            ("severe_samples", sev.severe_samples),
                            ("has_noise", est.noise is not None), ("bank_r", est.bank.r),
                            ("bank_l", est.bank.L)):
            p[_P[name]] = float(value)
        if est.noise is not None:
            p[_P["gate_c"]] = est.noise.gate_c
            p[_P["kappa"]] = est.noise.kappa
            p[_P["lam"]] = est.noise.cfg.forgetting
        self._off = est._off.astype(np.uint8)
        scratch = {"ybuf": np.empty((n, 6)), "rin_eff": np.empty((n, 3, 6)), "r_now": np.empty((n, 3, 6)),
                   "rows": np.empty(n, dtype=np.int64), "run_rows": np.empty(n, dtype=np.int64),
                   "work": np.empty((n, 3)), "ref": np.empty(n, dtype=np.int64),
                   "fixed": np.empty(3 * n, dtype=np.uint8)}
        for name, arr in scratch.items():
            self._set(name, arr)
        self._set("off", self._off)
        self._bound: tuple[object, ...] = ()
        self.rebind()
        # step() writes the first 15 slots at once: the inputs, r_input, q, then the outputs
        assert SLOTS[:15] == ("y", "meas", "u_mean", "d_mean", "u_wheel", "d_wheel", "u_gyro", "d_gyro",
                              "r_input", "q", "pose", "pose_cov", "sigma_out", "theta_out", "zeta_out")
        self._p_dt, self._p_rin = _P["dt"], _P["rin_mode"]
        self._tab_addr, self._par_addr = _addr(self.tab), _addr(self.par)

    def _set(self, name: str, arr: np.ndarray) -> None:
        if not arr.flags.c_contiguous:
            raise ValueError(f"StepKernel: {name} must be C-contiguous")
        self._keep[name] = arr
        self.tab[_S[name]] = _addr(arr)

    def _state_arrays(self) -> dict[str, np.ndarray]:
        est, bank = self.est, self.est.bank
        arrays = {"X": bank.X, "P": bank.P, "bank_params": bank._params, "bank_innov": bank._innov,
                  "bank_var": bank._var, "bank_hph": bank._hph, "bank_loglik": bank._loglik,
                  "initialised": est.initialised, "gap_count": est.gap_count, "measured": est.measured,
                  "sigma": est.sigma, "detect_run": est.detect_run, "iso_candidate": est.iso_candidate,
                  "iso_run": est.iso_run, "isolated": est.isolated, "clear_run": est.clear_run,
                  "severe_run": est.severe_run, "settle_left": est.settle_left, "zeta_hold": est.zeta_hold,
                  "input_sigma": est.input_sigma, "input_tau": est.input_tau, "r": est.r,
                  "r_used": est.r_used, "innovation": est.innovation, "innovation_var": est.innovation_var,
                  "nis": est.nis, "dof": est.dof}
        noise = est.noise
        if noise is not None:
            arrays.update({"frozen": noise.frozen, "n_nis": noise.nis, "n_invalid": noise.invalid,
                           "n_gated": noise.gated, "n_samples": noise.samples, "n_seen": noise._seen,
                           "n_lo": noise._lo, "n_hi": noise._hi, "n_startup_done": noise.startup_done})
        return arrays

    def rebind(self) -> bool:
        """(Re)build the state part of the table; False when an array has an unexpected layout (the
        caller then runs the reference)."""
        arrays = self._state_arrays()
        want = {"initialised": np.bool_, "measured": np.bool_, "frozen": np.bool_, "n_seen": np.bool_,
                "n_startup_done": np.bool_}
        for name, arr in arrays.items():
            dtype = want.get(name, np.int64 if arr.dtype.kind == "i" else np.float64)
            if arr.dtype != dtype or not arr.flags.c_contiguous or not arr.flags.writeable:
                self._bound = ()
                return False
            self._set(name, arr)
        self._bound = (self.est.bank.X, self.est.bank.P, self.est.r, self.est.sigma, self.est.measured)
        return True

    def step(self, y: np.ndarray, measured: np.ndarray, u_mean: np.ndarray, u_wheel: np.ndarray,
             dt: float, d_mean: np.ndarray, d_wheel: np.ndarray, u_gyro: np.ndarray, d_gyro: np.ndarray,
             r_input: np.ndarray | None, q: int) -> tuple[np.ndarray, ...] | None:
        """One compiled step (arguments already resolved by FaultEstimator.step: full-width y (B, 6),
        the bank's inputs (B, 2), r_input None, (B, 6) or (B, 3, 6), q the address of the bank's Q
        for dt).  Returns the snapshot arrays (pose (B, 3), pose_cov (B, 3, 3), sigma (B, 3), θ̂ (B, 2),
        ζ (B,)) when done, None when this tick needs the reference (nothing was changed then)."""
        est = self.est
        b = self._bound
        stale = (not b or b[0] is not est.bank.X or b[1] is not est.bank.P or b[2] is not est.r
                 or b[3] is not est.sigma or b[4] is not est.measured)
        if stale and not self.rebind():
            return None
        n = est.n
        two = (n, 2)
        if (y.shape != (n, 6) or measured.shape != (n,) or u_mean.shape != two or d_mean.shape != two
                or u_wheel.shape != two or d_wheel.shape != two or u_gyro.shape != two
                or d_gyro.shape != two
                or (r_input is not None and r_input.shape not in ((n, 6), (n, 3, 6)))):
            return None  # the reference runs (and says what is wrong): the C reads these blindly
        keep = (_c(y), np.ascontiguousarray(measured, dtype=np.bool_), _c(u_mean), _c(d_mean), _c(u_wheel),
                _c(d_wheel), _c(u_gyro), _c(d_gyro))
        if r_input is None:
            self.par[self._p_rin] = 0.0
            rin = None
            rin_addr = 0
        else:
            rin = _c(r_input)
            self.par[self._p_rin] = 2.0 if rin.ndim == 3 else 1.0
            rin_addr = _addr(rin)
        # the outputs in one fresh block (pose 3n, pose_cov 9n, sigma 3n, θ̂ 2n, ζ n doubles): one
        # allocation and one address; each output is a view of its own part
        block = np.empty(18 * n)
        base = _addr(block)
        out = (block[:3 * n].reshape(n, 3), block[3 * n:12 * n].reshape(n, 3, 3),
               block[12 * n:15 * n].reshape(n, 3), block[15 * n:17 * n].reshape(n, 2), block[17 * n:])
        # the table's slots y .. zeta_out are its first 15, in this order (SLOTS): one slice write
        self.tab[:15] = [*map(_addr, keep), rin_addr, q, base, base + 24 * n, base + 96 * n, base + 120 * n,
                         base + 136 * n]
        self.par[self._p_dt] = dt
        if self._step(self._tab_addr, self._par_addr):
            return None
        del keep, rin
        return out


def make_step_kernel(est: FaultEstimator) -> StepKernel | None:
    """The compiled step for est when the kernel loads, the bank is the compiled one and
    :func:`self_check` passed for est's configuration (once per process and configuration); else
    None (the estimator runs its numpy reference)."""
    lib = load()
    if lib is None or not isinstance(est.bank, bank_kernel.CompiledBank) or not est.bank.stall:
        return None
    key = (est.cfg, est.bank.r, est.bank.L)
    if key not in _checked:
        _checked[key] = self_check(est.cfg, est.bank.r, est.bank.L)
        if not _checked[key]:
            _log.warning("host/estimation/est_kernel.c does not reproduce FaultEstimator.step for this "
                         "configuration: running the numpy estimator (slower, same results)")
    return StepKernel(est, lib) if _checked[key] else None


#: (estimator config, r, L) -> whether the kernel reproduced the reference in :func:`self_check`
_checked: dict[tuple[object, float, float], bool] = {}


def _check_inputs(n: int, steps: int, seed: int, r: float, L: float) -> list[dict[str, object]]:
    """Fixed pseudo-random ticks for :func:`self_check`: robots driving and turning (the pose measured
    along the true path), robot 1's right wheel at half its effectiveness over steps 40-99 (detection,
    isolation, the θ settle, then recovery), robot 0's left wheel nearly dead from step 50 (a severe
    fault, ζ̂ held), robot 2's measurements partial (NaN components) and some ticks missing."""
    rng = np.random.default_rng(seed)
    pose = np.zeros((n, 3))
    pose[:, 0] = np.arange(n)
    ticks = []
    dt = 0.01
    for k in range(steps):
        u = np.column_stack([6.0 + 3.0 * np.sin(0.05 * k + np.arange(n)), 5.0 + 2.0 * np.cos(0.07 * k)
                             + np.zeros(n)])
        d = 1.02 * u
        theta = np.ones((n, 2))
        if 40 <= k < 100:
            theta[1 % n, 0] = 0.5
        if k >= 50:
            theta[0, 1] = 0.05
        w = u + (theta - 1.0) * d
        v, om = 0.5 * r * (w[:, 0] + w[:, 1]), r / (2.0 * L) * (w[:, 0] - w[:, 1])
        pose = pose + np.column_stack([dt * v * np.cos(pose[:, 2]), dt * v * np.sin(pose[:, 2]), dt * om])
        y = np.concatenate([pose + rng.normal(0.0, 0.005, (n, 3)), w + rng.normal(0.0, 0.05, (n, 2)),
                            om[:, None] + rng.normal(0.0, 0.003, (n, 1))], axis=1)
        measured = np.ones(n, dtype=bool)
        if n > 2:
            y[2, rng.random(6) < 0.3] = np.nan
            measured[2] = k % 7 != 3
        rin = None if k % 3 == 0 else np.abs(rng.normal(0.0, 1e-3, (n, 3, 6) if k % 3 == 1 else (n, 6)))
        ticks.append({"y": y, "measured": measured, "u": u, "d": d, "rin": rin})
    return ticks


def self_check(cfg: object, r: float, L: float) -> bool:
    """Run the estimator with the kernel and with its numpy reference side by side on fixed
    pseudo-random ticks (4 robots, 200 steps: faults detected, isolated, recovered, held; partial and missing
    measurements, a restart with unknown input, all three forms of the input variance) and say
    whether every output and state array agrees bit for bit."""
    from host.estimation.estimator import FaultEstimator

    # shorter windows and counts than cfg's, so that 200 steps reach every rule: the noise tracking,
    # recovery, the severe hold (the kernel's code does not depend on these values)
    h, sev = cfg.hypothesis, cfg.severity  # type: ignore[attr-defined]
    cfg_c = replace(cfg, hypothesis=replace(h, recover_samples=min(h.recover_samples, 20)),  # type: ignore[type-var]
                    severity=replace(sev, severe_samples=min(sev.severe_samples, 5)))
    noise = cfg_c.noise
    if noise.mode == "adaptive":  # a short start-up window: the kernel's part soon
        cfg_c = replace(cfg_c, noise=replace(noise, startup_samples=10, startup_segments=2))
    n = 4
    ref = FaultEstimator(n, cfg_c, r, L, compiled=False)  # type: ignore[arg-type]
    fast = FaultEstimator(n, cfg_c, r, L, compiled=True)  # type: ignore[arg-type]
    if fast._kernel is None:
        return False
    used = 0
    with np.errstate(all="ignore"):
        for k, tick in enumerate(_check_inputs(n, 200, 20261217, r, L)):
            if k == 90:
                for est in (ref, fast):
                    est.restart(3, (0.4, 0.2), 0.05)
            for est in (ref, fast):
                u, d = tick["u"], tick["d"]
                est.step(tick["y"], tick["measured"], u, u, 0.01, d, d, 0.98 * u, 0.98 * d,  # type: ignore[arg-type]
                         tick["rin"])  # type: ignore[arg-type]
            used += fast._kernel_ticks
            fast._kernel_ticks = 0
            if not _same(ref, fast):
                return False
    return used > 0


def _same(a: FaultEstimator, b: FaultEstimator) -> bool:
    """Whether two estimators' state and outputs are equal bit for bit (NaN where NaN)."""
    pairs = [(a.bank.X, b.bank.X), (a.bank.P, b.bank.P), (a.sigma, b.sigma), (a.innovation, b.innovation),
             (a.innovation_var, b.innovation_var), (a.nis, b.nis), (a.r_used, b.r_used), (a.r, b.r),
             (a.pose, b.pose), (a.pose_cov, b.pose_cov), (a._theta_out, b._theta_out),
             (a._zeta_out, b._zeta_out), (a.zeta_hold, b.zeta_hold), (a.input_sigma, b.input_sigma),
             (a.dof, b.dof), (a.gap_count, b.gap_count), (a.measured, b.measured),
             (a.detect_run, b.detect_run), (a.iso_candidate, b.iso_candidate), (a.iso_run, b.iso_run),
             (a.isolated, b.isolated), (a.clear_run, b.clear_run), (a.severe_run, b.severe_run),
             (a.settle_left, b.settle_left)]
    if a.noise is not None and b.noise is not None:
        pairs += [(a.noise.nis, b.noise.nis), (a.noise.samples, b.noise.samples),
                  (a.noise.gated, b.noise.gated), (a.noise.invalid, b.noise.invalid),
                  (a.noise.frozen, b.noise.frozen)]
    return all(x.shape == y.shape and np.array_equal(x, y, equal_nan=x.dtype.kind == "f") for x, y in pairs)


def input_variance(lib: ctypes.CDLL, omega0: np.ndarray, end: np.ndarray, dt: float, sigma_t: np.ndarray,
                   kappa: np.ndarray, rho: float, theta: np.ndarray, drive0: np.ndarray,
                   drive_end: np.ndarray) -> np.ndarray:
    """estimator.input_variance with theta (B, 3), compiled: (B, 3, 6)."""
    n = omega0.shape[0]
    th = theta if theta.dtype == np.float64 else np.ascontiguousarray(theta, dtype=np.float64)
    keep = (_c(omega0), _c(end), _c(np.asarray(sigma_t, dtype=float)), _c(np.asarray(kappa, dtype=float)),
            _c(drive0), _c(drive_end))
    out = np.empty((n, 3, 6))
    lib.daftc_input_variance(n, _addr(keep[0]), _addr(keep[1]), dt, _addr(keep[2]), _addr(keep[3]), rho,
                             _addr(th), th.strides[0] // 8, th.strides[1] // 8, _addr(keep[4]),
                             _addr(keep[5]), _addr(out))
    return out


def predict_pose(lib: ctypes.CDLL, pose: np.ndarray, scale: np.ndarray, means: list[np.ndarray],
                 drives: list[np.ndarray], dts: list[float], r: float, L: float) -> np.ndarray:
    """latency.predict_pose compiled: poses (B, 3) carried over the intervals' mean and drive_mean
    (B, 2) each, dts their lengths; (B, 3)."""
    n = pose.shape[0]
    keep = [_c(a) for a in means] + [_c(a) for a in drives]
    m = len(means)
    tab = np.array([*map(_addr, keep)] or [0], dtype=np.int64)  # the means' addresses, then the drives'
    dt_arr = np.array(dts or [0.0])
    ps, sc = _c(pose), _c(scale)
    out = np.empty((n, 3))
    t = _addr(tab)
    lib.daftc_predict_pose(n, _addr(ps), _addr(sc), m, t, t + 8 * m, _addr(dt_arr), r, L, _addr(out))
    return out


_helpers: list[ctypes.CDLL | None] = []  # [the library when the helpers passed their check, else None]


def helpers() -> ctypes.CDLL | None:
    """The library for :func:`input_variance` and :func:`predict_pose` when it loads and both
    reproduce their numpy references bit for bit on fixed pseudo-random inputs (checked once per
    process); None: the callers run the numpy references."""
    if not _helpers:
        lib = load()
        ok = lib is not None and _helpers_check(lib)
        if lib is not None and not ok:
            _log.warning("host/estimation/est_kernel.c's input_variance / predict_pose do not reproduce "
                         "the numpy references: running those")
        _helpers.append(lib if ok else None)
    return _helpers[0]


def _helpers_check(lib: ctypes.CDLL) -> bool:
    from host.estimation.estimator import input_variance_reference
    from host.estimation.latency import Interval, predict_pose_reference

    rng = np.random.default_rng(20261218)
    n = 7
    for k in range(20):
        w0, end = rng.uniform(-12.0, 12.0, (n, 2)), rng.uniform(-12.0, 12.0, (n, 2))
        if k % 4 == 1:
            end[0] = 0.0
            w0[1] = -end[1]
        d0, de = 1.05 * w0 + rng.normal(0.0, 0.5, (n, 2)), 1.05 * end + rng.normal(0.0, 0.5, (n, 2))
        x = np.concatenate([rng.uniform(-3.0, 3.0, (n, 3, 3)), rng.uniform(0.0, 1.2, (n, 3, 1)),
                            rng.normal(0.0, 0.1, (n, 3, 1))], axis=2)
        theta = x[:, :, 3]  # a strided view, as the controller passes the bank's
        args = (w0, end, 0.01 + 0.001 * k, np.array([0.002, 0.004]), np.array([0.01, 0.03]), 0.2, theta, d0,
                de)
        a, b = input_variance_reference(*args), input_variance(lib, *args)
        if a.shape != b.shape or not np.array_equal(a, b):
            return False
        pose = rng.uniform(-4.0, 4.0, (n, 3))
        scale = np.where(rng.random((n, 2)) < 0.3, rng.uniform(0.0, 1.0, (n, 2)), 1.0)
        ivs = [Interval(w0, w0, 0.01, None, rng.uniform(-12.0, 12.0, (n, 2)), end, d0,
                        rng.uniform(-12.0, 12.0, (n, 2)), de, i, 0.01 * i) for i in range(k % 4)]
        a = predict_pose_reference(pose, scale, ivs, 0.0325, 0.08)
        b = predict_pose(lib, pose, scale, [iv.mean for iv in ivs], [iv.drive_mean for iv in ivs],
                         [iv.dt for iv in ivs], 0.0325, 0.08)
        if not np.array_equal(a, b):
            return False
    return True


#: (motor config, τ_sum, τ_diff) -> whether daftc_twin_step reproduced the twin's step_parts
_twin_checked: dict[tuple[object, float, float], bool] = {}


def twin_lib(twin: object) -> ctypes.CDLL | None:
    """The library for :func:`twin_step` when twin is exactly a host.control.motor_model
    HealthyMotorTwin (not a subclass: the per-wheel twin stays numpy) and the kernel reproduces its
    ``step_parts`` bit for bit on fixed pseudo-random inputs (checked once per motor configuration);
    else None (the caller runs ``twin.step_parts``)."""
    from host.control.motor_model import HealthyMotorTwin

    if type(twin) is not HealthyMotorTwin:
        return None
    lib = load()
    if lib is None:
        return None
    key = (twin.motor, twin.tau_sum, twin.tau_diff)
    if key not in _twin_checked:
        _twin_checked[key] = _twin_check(lib, twin)
        if not _twin_checked[key]:
            _log.warning("host/estimation/est_kernel.c's twin step does not reproduce "
                         "HealthyMotorTwin.step_parts: running the numpy twin")
    return lib if _twin_checked[key] else None


def _motor_params(twin: object) -> np.ndarray:
    m = twin.motor  # type: ignore[attr-defined]
    return np.array([m.drive_gain, m.k_t / m.r_a, m.tau_coulomb, twin._damping, m.omega_max])  # type: ignore[attr-defined]


def twin_step(lib: ctypes.CDLL, twin: object, w0: np.ndarray, wd0: np.ndarray, duty: np.ndarray, dt: float,
              supply: np.ndarray | None, params: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
    """HealthyMotorTwin.step_parts compiled: (mean, end, drive_mean, drive_end), each (B, 2) (views of
    one fresh (4, B, 2) array).  params: :func:`_motor_params` of twin, if the caller keeps it."""
    n = w0.shape[0]
    f = _c(twin._factors(dt))  # type: ignore[attr-defined]
    mp = _motor_params(twin) if params is None else params
    a, b, d = _c(w0), _c(wd0), _c(duty)
    sup = None if supply is None else _c(supply)
    out = np.empty((4, n, 2))
    lib.daftc_twin_step(n, _addr(a), _addr(b), _addr(d), None if sup is None else _addr(sup), _addr(mp),
                        _addr(f), _addr(out))
    return out[0], out[1], out[2], out[3]


def _twin_check(lib: ctypes.CDLL, twin: object) -> bool:
    rng = np.random.default_rng(20261219)
    n = 9
    wmax = twin.motor.omega_max  # type: ignore[attr-defined]
    for k in range(24):
        w0 = rng.uniform(-1.2 * wmax, 1.2 * wmax, (n, 2))
        w0[0] = 0.0  # at rest
        w0[1] = (1e-10, -3e-3)  # at rest to the model, and creeping
        wd0 = w0 + rng.normal(0.0, 0.3, (n, 2))
        duty = rng.uniform(-1.3, 1.3, (n, 2))
        duty[2] = (0.0, 1e-4)  # too weak to break away
        w0[3], w0[4] = (0.005, -0.004), (-0.02, 0.03)  # coasting to a stop: friction would reverse it
        duty[3], duty[4] = (0.0, 1e-4), (-1e-4, 0.0)  # with drives too weak to hold it: stopped at 0
        supply = None if k % 2 else rng.uniform(5.0, 7.5, n)
        dt = 0.01 if k % 3 else 0.004 + 0.001 * k
        ref = twin.step_parts(w0, wd0, duty, dt, supply)  # type: ignore[attr-defined]
        got = twin_step(lib, twin, w0, wd0, duty, dt, supply)
        if not all(np.array_equal(x, y) for x, y in zip(ref, got, strict=True)):
            return False
    return True
