"""The EKF bank compiled: :class:`CompiledBank`, BatchedBank's predict and update as one C call each.

``bank_kernel.c`` holds the same equations as :class:`host.estimation.bank.BatchedBank` (the numpy
code stays the tested reference, and the fallback): per robot row and filter, the prediction
x⁺ = f(x, u_e), P⁺ = F P Fᵀ + Q, then the scalar-sequential update over the measured components of
y (x, y, φ, ω_R, ω_L, g_z), the innovations, their variances and H P⁻ Hᵀ, the log-likelihoods, the
θ and bias clips, the heading wrap and the symmetrised P.  numpy spends most of a tick of a small
team in the fixed cost of its ~150 calls on (B, 3, 5, 5) arrays; the kernel does the arithmetic
itself and costs about one foreign call.  It does the same double operations in the same order
as the numpy code except F P Fᵀ (computed on F's sparsity instead of a dense matmul), so the two
agree to rounding (tests/controller/test_bank_kernel.py: 1e-12 relative over long random runs),
not bit for bit; live runs and ``daftc replay`` use the same backend on a machine, so replay stays
bit-exact.

Built on first use with the host's C compiler (``cc``, else ``gcc``; flags without contraction into
fused multiply-adds and without fast-math) into a cache folder (``$DAFTC_CACHE_DIR``, else
``$XDG_CACHE_HOME/daftc``, else ``~/.cache/daftc``), named by a hash of the source and the flags,
written atomically (a temporary file, then ``os.replace``).  Without a compiler, when the build
fails, or with ``DAFTC_BANK=numpy``, :func:`load` returns None and the estimator runs the numpy
BatchedBank (the same results to rounding, slower).  Before the first compiled bank of a
configuration is made, :func:`self_check` runs both on fixed inputs: if an equation of bank.py
changed without its twin here, they disagree, a warning is logged and the numpy bank runs.

Shapes as in host/estimation/bank.py: B robots, 3 filters, state 5, measurement 6; the update's
``innov``, ``var``, ``hph`` (k, 3, 6) and the returned log-likelihoods (k, 3) are views of buffers
the bank reuses on the next update (the estimator copies what it keeps).
"""

from __future__ import annotations

import ctypes
import logging
import os
from pathlib import Path

import numpy as np

from host import ckernel
from host.ckernel import addr as _addr
from host.errors import EstimatorError
from host.estimation import process_model as pm
from host.estimation.bank import BatchedBank
from host.estimation.config import EkfConfig

SOURCE = Path(__file__).with_name("bank_kernel.c")
FLAGS = ("-O2", "-shared", "-fPIC", "-std=c11", "-ffp-contract=off", "-fno-fast-math")
ENV = "DAFTC_BANK"  # "numpy": never load the kernel

_log = logging.getLogger(__name__)
_loaded: ctypes.CDLL | None = None
_tried = False
_ptr = ctypes.c_void_p
_long = ctypes.c_long
_dbl = ctypes.c_double


def build(target_dir: Path | None = None, compiler: str | None = None) -> Path | None:
    """The shared library for this source and these flags, built if missing (None: no compiler,
    or the build failed).  compiler overrides the search for ``cc`` / ``gcc``."""
    return ckernel.build("bank_kernel", (SOURCE,), FLAGS, target_dir, compiler)


def _bind(lib: ctypes.CDLL) -> bool:
    pred = lib.daftc_bank_predict
    pred.restype = None
    pred.argtypes = (_long, _long, _ptr, _ptr, _ptr, _ptr, _ptr, _dbl, _ptr, _dbl, _dbl, ctypes.c_int)
    upd = lib.daftc_bank_update
    upd.restype = None
    upd.argtypes = (_long, _long, _ptr, _ptr, _ptr, _ptr, _ptr, _ptr, _ptr, _ptr, _ptr, _ptr, _ptr, _ptr,
                    _ptr, _ptr)
    return True


def load() -> ctypes.CDLL | None:
    """The kernel library (built on first use), or None: use the numpy BatchedBank."""
    global _loaded, _tried
    if _tried:
        return _loaded
    _tried = True
    if os.environ.get(ENV, "").lower() == "numpy":
        return None
    path = build()
    if path is None:
        return None
    lib = ckernel.open_library(path, _bind)
    if lib is None:
        return None
    _loaded = lib
    return lib


def reference_has_stall_rule(cfg: EkfConfig, r: float, L: float) -> bool:
    """Whether the numpy BatchedBank applies the fault filters' stall rule (its ``_effective`` returns
    (u_e, turns)) and takes R per filter, (B, 3, 6); the kernel then does the same.  (The two bank
    versions met during a merge; with both in, this is always True.)"""
    probe = BatchedBank(1, cfg, r, L)
    out = probe._effective(np.ones((1, pm.N_FILTERS)), np.ones((1, 2)), np.ones((1, 2)))
    return isinstance(out, tuple)


def _c(a: np.ndarray) -> np.ndarray:
    """a as a C-contiguous float64 array (itself when it already is one)."""
    if a.dtype == np.float64 and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(a, dtype=np.float64)


class CompiledBank(BatchedBank):
    """:class:`BatchedBank` whose predict and update run in ``bank_kernel.c`` (one call each per
    tick for every robot and filter).  X (B, 3, 5) and P (B, 3, 5, 5) are updated in place."""

    def __init__(self, n_robots: int, cfg: EkfConfig, r: float, L: float, lib: ctypes.CDLL) -> None:
        super().__init__(n_robots, cfg, r, L)
        self._lib = lib
        self._predict = lib.daftc_bank_predict
        self._update = lib.daftc_bank_update
        shape = (n_robots, pm.N_FILTERS, pm.DIM_Y)
        self._innov, self._var, self._hph = np.empty(shape), np.empty(shape), np.empty(shape)
        self._loglik = np.empty((n_robots, pm.N_FILTERS))
        self._out = tuple(_addr(a) for a in (self._innov, self._var, self._hph, self._loglik))
        self.stall = reference_has_stall_rule(cfg, r, L)
        # r, L, θ bounds, bias bound, stall rule, R per filter (set per update)
        self._params = np.array([r, L, cfg.theta_min, cfg.theta_max, cfg.bias_max, float(self.stall), 0.0])
        self._q_addr: tuple[float, np.ndarray, int] = (np.nan, np.empty(0), 0)

    def _state(self) -> tuple[int, int]:
        """The addresses of X and P (made C-contiguous float64 first, should anyone have replaced them)."""
        self.X, self.P = _c(self.X), _c(self.P)
        return _addr(self.X), _addr(self.P)

    def _q_ptr(self, dt: float) -> int:
        if dt != self._q_addr[0]:
            q = np.ascontiguousarray(self._q(dt))
            self._q_addr = (dt, q, _addr(q))
        return self._q_addr[2]

    def _rows(self, rows: np.ndarray) -> tuple[int, int | None, np.ndarray | None]:
        """(k, address of the int64 rows or None for every row in order, the array kept alive)."""
        k = len(rows)
        if k == self.n_robots:  # the estimator's rows are sorted and distinct: all rows, in order
            return k, None, None
        idx = np.ascontiguousarray(rows, dtype=np.int64)
        return k, _addr(idx), idx

    def predict(self, u_mean: np.ndarray, dt: float, rows: np.ndarray, d_mean: np.ndarray | None = None
                ) -> None:
        if len(rows) == 0:
            return
        k, rows_addr, keep = self._rows(rows)
        u = _c(u_mean)
        d = u if d_mean is None else _c(d_mean)
        x_addr, p_addr = self._state()
        self._predict(self.n_robots, k, rows_addr, x_addr, p_addr, _addr(u), _addr(d), dt,
                      self._q_ptr(dt), self.r, self.L, int(self.stall))
        del keep

    def update(self, y: np.ndarray, u_wheel: np.ndarray, u_gyro: np.ndarray, rows: np.ndarray,
               r: np.ndarray, d_wheel: np.ndarray | None = None, d_gyro: np.ndarray | None = None
               ) -> np.ndarray:
        if len(rows) == 0:
            self.innov = self.var = self.hph = np.empty((0, pm.N_FILTERS, pm.DIM_Y))
            return np.empty((0, pm.N_FILTERS))
        k, rows_addr, keep = self._rows(rows)
        yy, rr = _c(y), _c(r)
        if rr.ndim == 3 and not self.stall:
            raise EstimatorError("CompiledBank: R per filter (B, 3, 6) needs the bank with the stall rule")
        self._params[6] = 1.0 if rr.ndim == 3 else 0.0
        uw, ug = _c(u_wheel), _c(u_gyro)
        dw = uw if d_wheel is None else _c(d_wheel)
        dg = ug if d_gyro is None else _c(d_gyro)
        x_addr, p_addr = self._state()
        self._update(self.n_robots, k, rows_addr, x_addr, p_addr, _addr(yy), _addr(uw), _addr(dw),
                     _addr(ug), _addr(dg), _addr(rr), _addr(self._params), *self._out)
        del keep
        self.innov, self.var, self.hph = self._innov[:k], self._var[:k], self._hph[:k]
        return self._loglik[:k]


#: (ekf config, r, L) -> whether the kernel reproduced the numpy bank on :func:`self_check`'s inputs
_checked: dict[tuple[EkfConfig, float, float], bool] = {}
CHECK_RTOL = 1e-9


def self_check(lib: ctypes.CDLL, cfg: EkfConfig, r: float, L: float) -> bool:
    """Run the kernel and the numpy BatchedBank side by side on fixed pseudo-random inputs (6 robots,
    40 steps: partial measurements, row subsets, wraps, both input models, θ pushed to its clips)
    and say whether they agree to CHECK_RTOL.  A guard against the two drifting apart (an equation
    changed in bank.py and not in bank_kernel.c): the estimator then runs numpy, never a kernel
    that computes something else."""
    n = 6
    rng = np.random.default_rng(20261217)
    ref, fast = BatchedBank(n, cfg, r, L), CompiledBank(n, cfg, r, L, lib)
    for i in range(n):
        pose = rng.uniform(-3.0, 3.0, 3)
        ref.initialise(i, pose)
        fast.initialise(i, pose)
    noise = np.array([1e-5, 1e-5, 1e-4, 0.04, 0.04, 1e-5])
    per_filter = fast.stall  # the bank version with the stall rule also takes R per filter
    with np.errstate(all="ignore"):
        for k in range(40):
            u = rng.uniform(-12.0, 12.0, (n, 2))
            if k % 5 == 2:  # wheels at rest, or creeping against their drive: the stall rule's cases
                u[1] = 0.0
                u[2, 0] = 0.02
            d = None if k % 4 == 0 else 1.05 * u + rng.uniform(-0.3, 0.3, (n, 2))
            if d is not None and k % 5 == 2:
                d[2, 0] = 0.5
            rows = np.arange(n) if k % 3 else np.array([0, 2, 3, 5])
            for bank in (ref, fast):
                bank.predict(u, 0.01 + 0.002 * (k % 5), rows, d)
            y = np.concatenate([ref.X[:, 0, :3] + rng.normal(0.0, 0.02, (n, 3)),
                                (0.3 if k > 30 else 1.0) * u + rng.normal(0.0, 0.3, (n, 2)),
                                rng.normal(0.0, 0.5, (n, 1))], axis=1)
            y[rng.random((n, 6)) < 0.2] = np.nan
            rv = noise * rng.uniform(1.0, 3.0, (n, 6))
            if per_filter and k % 2:
                rv = rv[:, None, :] * rng.uniform(1.0, 2.0, (n, 3, 6))  # R per filter
            ug = 0.97 * u
            dg = None if d is None else 0.97 * d
            la = ref.update(y, u, ug, rows, rv, d, dg)
            lb = fast.update(y, u, ug, rows, rv, d, dg)
            for a, b in ((la, lb), (ref.X, fast.X), (ref.P, fast.P), (ref.innov, fast.innov),
                         (ref.var, fast.var), (ref.hph, fast.hph)):
                if a.shape != b.shape or not np.array_equal(np.isnan(a), np.isnan(b)):
                    return False
                fin = np.isfinite(a)
                if not np.array_equal(fin, np.isfinite(b)):
                    return False
                if fin.any() and np.abs(a[fin] - b[fin]).max() > CHECK_RTOL * max(1.0, np.abs(a[fin]).max()):
                    return False
    return True


def make_batched_bank(n_robots: int, cfg: EkfConfig, r: float, L: float) -> BatchedBank:
    """The compiled bank when the kernel loads and passes :func:`self_check` for this configuration
    (checked once per process and configuration), else the numpy BatchedBank."""
    lib = load()
    if lib is None:
        return BatchedBank(n_robots, cfg, r, L)
    key = (cfg, r, L)
    if key not in _checked:
        _checked[key] = self_check(lib, cfg, r, L)
        if not _checked[key]:
            _log.warning("host/estimation/bank_kernel.c does not reproduce BatchedBank for this "
                         "configuration: running the numpy bank (slower, same results)")
    if not _checked[key]:
        return BatchedBank(n_robots, cfg, r, L)
    return CompiledBank(n_robots, cfg, r, L, lib)
