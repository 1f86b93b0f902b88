"""The safety filter's screening step as one C call (host/control/safety_kernel.c).

Most ticks no robot needs a QP: the filter's numpy screening (points ahead, the nominal wheel
speeds, every candidate pair's barrier row, the board's states, the smallest distance) is then all
it does, about 40 small numpy calls, 0.3-0.9 ms at 64 robots on the loaded 2-core VM.  The kernel
does the same double operations in one foreign call and answers "which rows need a QP"; when any
does, :class:`host.control.safety_filter.SafetyFilter` runs its numpy filter for that tick (the
plain reference), so the QPs and the commands they give are the reference's own.

Built on first use with the host's C compiler into the kernel cache (host.ckernel), like the
team law's kernel; no compiler, a failed build, ``DAFTC_SAFETY=numpy`` or a failed self check (the
kernel against the numpy filter on fixed inputs, SafetyFilter.self_check) run the numpy filter.
"""

from __future__ import annotations

import ctypes
import logging
import os
from pathlib import Path

import numpy as np

from host import ckernel
from host.ckernel import addr as _addr

SOURCE = Path(__file__).with_name("safety_kernel.c")
FLAGS = ("-O2", "-shared", "-fPIC", "-std=c11", "-ffp-contract=off", "-fno-fast-math")
ENV = "DAFTC_SAFETY"  # "numpy": the safety filter runs its numpy screening (the plain reference)
PARAMS = ("ell", "k", "lat", "r2", "base", "max_speed", "max_age", "gamma", "wheel_limit", "k_t", "r_a",
          "tau_coulomb", "damping", "decay", "steps", "t", "screen")
PAR = {name: i for i, name in enumerate(PARAMS)}
INPUTS = ("poses", "cos", "sin", "eta", "theta", "supply", "duty", "active", "known", "board_p", "board_u",
          "board_cap", "board_coop", "board_known", "board_t_pub", "board_age")
OUTPUTS = ("p", "gR", "gL", "eta0", "need", "u_obs", "cap", "result")
SLOTS = INPUTS + OUTPUTS

_log = logging.getLogger(__name__)
_loaded: ctypes.CDLL | None = None
_tried = False


def wanted() -> bool:
    """Whether the environment allows the kernel (``DAFTC_SAFETY`` is not ``numpy``)."""
    return os.environ.get(ENV, "").lower() != "numpy"


def load() -> ctypes.CDLL | None:
    """The kernel library (built on first use), or None: the numpy screening runs."""
    global _loaded, _tried
    if not wanted():
        return None
    if _tried:
        return _loaded
    _tried = True
    path = ckernel.build("safety_kernel", (SOURCE,), FLAGS)
    if path is None:
        return None
    lib = ckernel.open_library(path, _bind)
    if lib is None:
        return None
    _loaded = lib
    return lib


def _bind(lib: ctypes.CDLL) -> bool:
    fn = lib.daftc_safety_screen
    fn.restype = None
    fn.argtypes = (ctypes.c_void_p, ctypes.c_long, ctypes.c_void_p)
    if lib.daftc_safety_params() != len(PARAMS):
        _log.warning("safety_kernel: the library's layout differs from safety_kernel.py; numpy runs")
        return False
    return True


class Screen:
    """One filter's kernel call: its output buffers, parameter vector and address table.

    Outputs after :meth:`run` (B robots): p, gR, gL, eta0, u_obs (B, 2) float64; need (B,) bool;
    cap (B,) float64; result (4,): rows needing a QP, the smallest squared centre distance (inf:
    none), its rows a, b (-1: none)."""

    def __init__(self, lib: ctypes.CDLL, n: int, params: dict[str, float]) -> None:
        self._fn = lib.daftc_safety_screen
        self.n = n
        self.par = np.array([float(params.get(k, 0.0)) for k in PARAMS])
        self.p, self.gR, self.gL, self.eta0, self.u_obs = (np.zeros((n, 2)) for _ in range(5))
        self.need = np.zeros(n, dtype=bool)
        self.cap = np.zeros(n)
        self.result = np.zeros(4)
        self.table = np.zeros(len(SLOTS), dtype=np.uintp)
        self._bound: list[np.ndarray | None] = [None] * len(SLOTS)
        for name in OUTPUTS:
            self._bind(SLOTS.index(name), getattr(self, name))
        self._table_addr = _addr(self.table)
        self._par_addr = _addr(self.par)

    def _bind(self, slot: int, a: np.ndarray) -> None:
        if a is not self._bound[slot]:
            self._bound[slot] = a  # kept alive: its address stays valid while it is in the table
            self.table[slot] = _addr(a)

    def run(self, arrays: tuple[np.ndarray, ...], t: float, decay: float, screen: bool) -> None:
        """arrays: the INPUTS in order, already float64 / int64 / bool and C-contiguous with the
        shapes of the C source's header; t the filter's time, decay e^(−dt/T), screen: look at the
        pairs at all (False: one robot and no arena)."""
        bound, table = self._bound, self.table  # _bind inlined (16 arrays a tick)
        for slot, a in enumerate(arrays):
            if a is not bound[slot]:
                bound[slot] = a  # kept alive: its address stays valid while it is in the table
                table[slot] = _addr(a)
        par = self.par
        par[PAR["t"]] = t
        par[PAR["decay"]] = decay
        par[PAR["screen"]] = 1.0 if screen else 0.0
        self._fn(self._table_addr, self.n, self._par_addr)
