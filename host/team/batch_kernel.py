"""The batched agents' control law compiled: :class:`TeamLaw`, one C call per tick for every robot.

``batch_kernel.c`` runs, for each active row of a :class:`host.team.batch.AgentBatch`, what
:meth:`host.team.agent.RobotAgent.control` computes after the team rules: the formation reference,
the Kanayama tracker, the inverse kinematics, e_i, γ_i from the agent's own error mailbox, the duty
rate limit and the distributed SMC with the inverse motor model, updating the SMC state in place.
The inverse motor model is per row and wheel: the ``wheel`` slot (B, 2, 4) is the batch's
``SmcBank.wheel`` (host.control.batch.wheel_table: each calibrated robot's own wheels, the nominal
motor's constants for the others).
The per-agent Python (host.team.agent, host.control.*) is the tested plain reference and the
numpy law (host.control.batch) the fallback; the kernel does the same double operations in the
same order as the scalar Python, with the C library's cos, sin, atan2, sqrt and remainder (the ones
``math`` calls), built without FMA contraction and without fast-math, so its commands are the
per-agent ones bit for bit (tests/controller/test_batch_equivalence.py runs whole missions both
ways).  A load-time self check (:func:`self_check`) compares it with the scalar code on fixed
inputs; if they differ (an equation changed on one side only) a warning is logged and the numpy
law runs.

Why compiled and not numpy: at 4 robots the numpy law's ~60 array operations cost more than the
four agents' scalar Python (which is why the controller batched only from 8 robots); one foreign
call with its arrays passed as one table of addresses costs a few µs at any team size.

Built on first use with the host's C compiler into the kernel cache (host.ckernel), like the EKF
bank's kernel.  ``DAFTC_AGENTS=numpy`` never loads it (the numpy law runs); ``DAFTC_AGENTS=per-agent``
makes the controller's default run one RobotAgent per robot (the reference).

Coupling stays message-only: the kernel reads a row's neighbours' e_j from that agent's own mailbox
row of the team bus (``InProcessBus.mailbox_arrays``, [receiver, sender]), never from another
agent's state.
"""

from __future__ import annotations

import ctypes
import logging
import math
import os
from pathlib import Path

import numpy as np

from host import ckernel
from host.ckernel import addr
from host.control.batch import wheel_table
from host.control.dynamics import WheelDynamics
from host.control.motor_model import DUTY_STEPS, WheelMotor, WheelParams
from host.team.config import TeamControllerConfig

SOURCE = Path(__file__).with_name("batch_kernel.c")
FLAGS = ("-O2", "-shared", "-fPIC", "-std=c11", "-ffp-contract=off", "-fno-fast-math")
ENV = "DAFTC_AGENTS"  # "numpy": the numpy law; "per-agent": the controller's default runs RobotAgents
OUT_COLS = 15  # out (B, 15): reference x, y, φ, v, ω; η_υ (R, L); e (R, L); γ (R, L); τ (R, L); duty (R, L)
PARAMS = ("t", "transition", "k_x", "k_y", "k_phi", "v_max", "r", "L", "wheel_speed_limit", "C", "lam",
          "beta", "K", "phi", "tau_limit", "theta_min", "compensate", "anti_windup", "cv", "rho", "m11",
          "m12", "dt", "max_step", "steps", "bounds", "two_pi")
_T, _DT = PARAMS.index("t"), PARAMS.index("dt")
# the address table's slots (daftc_team_law_packed)
SLOTS = ("rows", "path", "rate", "off_from", "off_to", "blend_start", "poses", "eta_out", "theta",
         "supply", "last_duty", "int_e", "int_g", "prev_ref", "has_prev", "mb_values", "mb_weight",
         "recv", "nb_cols", "nb_w", "nb_real", "wheel", "p", "out")
SLOT = {name: i for i, name in enumerate(SLOTS)}
STAGED = ("rows", "path", "poses", "eta_out", "theta", "supply", "rate", "last_duty")  # TeamLaw's own buffers

_log = logging.getLogger(__name__)
_loaded: ctypes.CDLL | None = None
_tried = False


def build(target_dir: Path | None = None, compiler: str | None = None) -> Path | None:
    """The shared library for this source and these flags, built if missing (None: no compiler, or
    the build failed)."""
    return ckernel.build("batch_kernel", (SOURCE,), FLAGS, target_dir, compiler)


def wanted() -> bool:
    """Whether the environment allows the compiled law (``DAFTC_AGENTS`` is not numpy / per-agent)."""
    return os.environ.get(ENV, "").lower() not in ("numpy", "per-agent")


def per_agent_forced() -> bool:
    """``DAFTC_AGENTS=per-agent``: the controller's ``agents="auto"`` runs one RobotAgent each."""
    return os.environ.get(ENV, "").lower() == "per-agent"


def load() -> ctypes.CDLL | None:
    """The kernel library (built on first use), or None: use the numpy law."""
    global _loaded, _tried
    if not wanted():
        return None
    if _tried:
        return _loaded
    _tried = True
    path = build()
    lib = None if path is None else open_library(path)
    if lib is None:
        return None
    if not self_check(lib):
        _log.warning("batch_kernel: the compiled control law differs from the per-agent Python on the "
                     "self check; the numpy law runs")
        return None
    _loaded = lib
    return lib


def _bind(lib: ctypes.CDLL) -> bool:
    fn = lib.daftc_team_law_packed
    fn.restype = None
    fn.argtypes = (ctypes.c_void_p, ctypes.c_long, ctypes.c_long, ctypes.c_long, ctypes.c_long)
    deliver = lib.daftc_deliver_errors
    deliver.restype = None
    deliver.argtypes = (ctypes.c_void_p, ctypes.c_long, ctypes.c_long, ctypes.c_double)
    weights = lib.daftc_mailbox_weights
    weights.restype = None
    weights.argtypes = (ctypes.c_void_p, ctypes.c_long, ctypes.c_long, ctypes.c_void_p)
    if lib.daftc_team_law_params() != len(PARAMS) or lib.daftc_team_law_out_cols() != OUT_COLS:
        _log.warning("batch_kernel: the library's layout differs from batch_kernel.py; numpy law")
        return False
    return True


def open_library(path: Path) -> ctypes.CDLL | None:
    """The built library at path with its entry point bound, or None (not loadable, another layout)."""
    return ckernel.open_library(path, _bind)


def params(cfg: TeamControllerConfig) -> np.ndarray:
    """The kernel's parameter vector (len(PARAMS),) for cfg; t and dt are set per call."""
    dyn = WheelDynamics.from_config(cfg.robot)
    smc, tr = cfg.smc, cfg.tracker
    bounds = smc.max_duty_step < 2 * DUTY_STEPS  # smc.duty_bounds: None when the limit cannot bind
    values = {"t": 0.0, "transition": cfg.formation.transition_time, "k_x": tr.k_x, "k_y": tr.k_y,
              "k_phi": tr.k_phi, "v_max": tr.v_max, "r": cfg.robot.r, "L": cfg.robot.L,
              "wheel_speed_limit": tr.wheel_speed_limit, "C": smc.C, "lam": smc.lam, "beta": smc.beta,
              "K": smc.K, "phi": smc.phi, "tau_limit": smc.tau_limit, "theta_min": smc.theta_min,
              "compensate": float(smc.compensate_effectiveness), "anti_windup": float(smc.anti_windup),
              "cv": dyn.cv, "rho": dyn.rho, "m11": dyn.m11, "m12": dyn.m12, "dt": 0.0,
              "max_step": float(smc.max_duty_step), "steps": float(DUTY_STEPS), "bounds": float(bounds),
              "two_pi": 2 * math.pi}
    return np.array([float(values[k]) for k in PARAMS])


class TeamLaw:
    """The compiled law of one AgentBatch of B rows: its parameter vector, its output buffer out
    (B, OUT_COLS), the buffers of the per-tick inputs (:data:`STAGED`; the caller writes them in
    place, so their addresses never change) and the address table (len(SLOTS),) the kernel reads.
    :meth:`bind` points a slot at an array the batch owns (the SMC state, the offsets, the
    mailboxes, the neighbour tables; rebinding costs only when the array was replaced), :meth:`call`
    runs the kernel once."""

    def __init__(self, lib: ctypes.CDLL, cfg: TeamControllerConfig, n: int) -> None:
        self._fn = lib.daftc_team_law_packed
        self.p = params(cfg)
        self.out = np.zeros((n, OUT_COLS))
        self.table = np.zeros(len(SLOTS), dtype=np.uintp)
        self._table_addr = addr(self.table)
        self._keep: list[np.ndarray | None] = [None] * len(SLOTS)  # the arrays whose addresses are in
        # the per-tick inputs, written in place by the caller: rows (B,) int64, path (B, 9), poses (B, 3),
        # eta_out, theta (B, 2), supply, rate (B,), last_duty (B, 2) int64
        self.rows = np.zeros(n, dtype=np.int64)
        self.path = np.zeros((n, 9))
        self.poses = np.zeros((n, 3))
        self.eta_out = np.zeros((n, 2))
        self.theta = np.ones((n, 2))
        self.supply = np.zeros(n)
        self.rate = np.ones(n)
        self.last_duty = np.zeros((n, 2), dtype=np.int64)
        for name in STAGED:
            self.bind(name, getattr(self, name))
        # the wheels' inverse motor model (B, 2, 4), nominal until the batch binds its SmcBank's table
        self.bind("wheel", wheel_table(n, cfg.robot.motor))
        self.bind("p", self.p)
        self.bind("out", self.out)
        # stage_mailbox_weights' own table (times, ticks, has, out) and scalars (now, full, max, span)
        self._weights = lib.daftc_mailbox_weights
        self._wkeep: list[np.ndarray | None] = [None] * 4
        self._wtab = np.zeros(4, dtype=np.uintp)
        self._wq = np.zeros(4)
        self._wtab_addr, self._wq_addr = addr(self._wtab), addr(self._wq)

    def bind(self, name: str, a: np.ndarray) -> None:
        """Point slot ``name`` at a (C-contiguous, of the kernel's dtype; kept alive here)."""
        slot = SLOT[name]
        if self._keep[slot] is not a:
            if not a.flags.c_contiguous:
                raise ValueError(f"batch_kernel: {name} must be C-contiguous")
            self._keep[slot] = a
            self.table[slot] = addr(a)

    def stage_weights(self, w: np.ndarray) -> None:
        """Copy the mailbox weights (R, R) into the law's own buffer (made on first use, and again
        should R change), whose address stays in the table."""
        buf = self._keep[SLOT["mb_weight"]]
        if buf is None or buf.shape != w.shape or buf is w:
            buf = np.empty(w.shape)
            self._keep[SLOT["mb_weight"]] = None
            self.bind("mb_weight", buf)
        buf[...] = w

    def stage_mailbox_weights(self, times: np.ndarray, ticks: np.ndarray, has: np.ndarray, now: float,
                              oldest: int, full: float, max_age: float) -> np.ndarray:
        """Compute the mailbox weights (R, R) straight into the law's buffer, in C: what
        host.team.neighbours.NeighbourWeights.matrix gives for the bus's mailbox arrays times (R, R)
        float64, ticks (R, R) int64 and has (R, R) bool (C-contiguous) at ``now`` (s), with ``oldest``
        = the reader's tick - 1 - team.message_max_age, bit for bit.  The arrays' addresses are bound
        once, and again only when one of them is another object; returns the buffer."""
        buf = self._keep[SLOT["mb_weight"]]
        if buf is None or buf.shape != times.shape:
            buf = np.empty(times.shape)
            self._keep[SLOT["mb_weight"]] = None
            self.bind("mb_weight", buf)
        wk = self._wkeep
        if wk[0] is not times or wk[1] is not ticks or wk[2] is not has or wk[3] is not buf:
            for a, dtype in ((times, np.float64), (ticks, np.int64), (has, np.bool_)):
                if a.dtype != dtype or not a.flags.c_contiguous or a.shape != times.shape:
                    raise ValueError("batch_kernel: the mailbox arrays must be C-contiguous (R, R) "
                                     "float64, int64 and bool")
            self._wkeep = [times, ticks, has, buf]
            self._wtab[:] = [addr(times), addr(ticks), addr(has), addr(buf)]
        q = self._wq
        q[0], q[1], q[2], q[3] = now, full, max_age, max_age - full
        self._weights(self._wtab_addr, times.size, oldest, self._wq_addr)
        return buf

    def call(self, t: float, dt: float, n_active: int, path_per_row: bool, n_bus: int, deg: int
             ) -> np.ndarray:
        """The kernel over the first n_active entries of ``rows``; returns out (B, OUT_COLS) (rows
        not named are left as they were)."""
        self.p[_T] = t
        self.p[_DT] = dt
        self._fn(self._table_addr, n_active, int(path_per_row), n_bus, deg)
        return self.out

    def run(self, t: float, dt: float, n_active: int, path_per_row: bool, n_bus: int, deg: int,
            arrays: dict[str, np.ndarray]) -> np.ndarray:
        """:meth:`call` after copying the staged inputs of ``arrays`` into their buffers and binding
        the others (a convenience for tests and the self check)."""
        for name, a in arrays.items():
            if name == "mb_weight":
                self.stage_weights(a)
            elif name in STAGED:
                buf = getattr(self, name)
                buf[:len(a)] = a
            else:
                self.bind(name, a)
        return self.call(t, dt, n_active, path_per_row, n_bus, deg)


def _scalar_law(cfg: TeamControllerConfig, k: int, s: dict) -> list[float]:
    """What the per-agent Python computes for row k of the self check's inputs (host.control.*)."""
    from host.control.formation import robot_reference
    from host.control.smc import DistributedSmc, duty_bounds
    from host.control.tracker import kanayama, wheel_speeds
    from host.control.trajectory import PathSample

    class _Path:
        def sample(self, _s: float) -> PathSample:
            return PathSample(*s["path"][k].tolist())

    T = cfg.formation.transition_time
    w = 1.0 if T <= 0 else min(max((s["t"] - float(s["blend_start"][k])) / T, 0.0), 1.0)
    a, b = s["off_from"][k].tolist(), s["off_to"][k].tolist()
    off = (a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1]))
    ref = robot_reference(_Path(), 0.0, float(s["rate"][k]), off)
    x, y, phi = s["poses"][k].tolist()
    v, om = kanayama(ref, x, y, phi, cfg.tracker)
    eta_ref = wheel_speeds(v, om, cfg.robot.r, cfg.robot.L, cfg.tracker.wheel_speed_limit)
    eta = s["eta_out"][k].tolist()
    e = (eta[0] - eta_ref[0], eta[1] - eta_ref[1])
    g0 = g1 = 0.0
    me = int(s["recv"][k])
    for d in range(s["nb_w"].shape[1]):
        if not s["nb_real"][k, d]:
            continue
        j = int(s["nb_cols"][k, d])
        aw = float(s["mb_weight"][me, j])
        if not aw:  # host.team.agent: a message of weight 0 is left out, else a_ij is scaled by it
            continue
        a = float(s["nb_w"][k, d]) * aw
        ej = s["mb_values"][me, j].tolist()
        g0 += a * (e[0] - ej[0])
        g1 += a * (e[1] - ej[1])
    smc = DistributedSmc(cfg.smc, WheelDynamics.from_config(cfg.robot), cfg.robot.motor, s["wheels"][k])
    smc.int_e, smc.int_g = s["int_e"][k].tolist(), s["int_g"][k].tolist()
    smc.prev_ref = tuple(s["prev_ref"][k].tolist()) if s["has_prev"][k] else None
    last = s["last_duty"][k].tolist()
    bounds = duty_bounds((last[0], last[1]), cfg.smc.max_duty_step, DUTY_STEPS)
    th = s["theta"][k].tolist()
    out = smc.step(tuple(eta), eta_ref, e, (g0, g1), (th[0], th[1]), s["dt"], float(s["supply"][k]), bounds)
    return [ref.x, ref.y, ref.phi, ref.v, ref.omega, eta_ref[0], eta_ref[1], e[0], e[1], g0, g1,
            out.torque[0], out.torque[1], out.duty[0], out.duty[1], *smc.int_e, *smc.int_g]


def self_check(lib: ctypes.CDLL, cfg: TeamControllerConfig | None = None) -> bool:
    """Run the kernel and the scalar Python side by side on fixed pseudo-random inputs (24 rows:
    saturated and rate-limited duties, a path at rest, isolated wheels, stale and missing neighbour
    messages, weighted ones, calibrated wheels on every other row) and say whether they agree to
    the last bit."""
    cfg = cfg if cfg is not None else TeamControllerConfig()
    n, deg = 24, 3
    rng = np.random.default_rng(20261217)
    path = np.column_stack([rng.uniform(-2, 2, (n, 2)), rng.uniform(-0.3, 0.3, (n, 2)),
                            rng.uniform(-1, 1, (n, 2)), rng.uniform(-4, 4, n), rng.uniform(-1, 1, (n, 2))])
    path[3, 2:4] = 0.0  # a path at rest: the heading is held
    path[3, 7] = 0.0
    s: dict = {
        "t": 1.5, "dt": 0.01, "path": np.ascontiguousarray(path),
        "rate": rng.uniform(0.3, 1.0, n), "off_from": rng.uniform(-0.5, 0.5, (n, 2)),
        "off_to": rng.uniform(-0.5, 0.5, (n, 2)), "blend_start": rng.uniform(0.0, 3.0, n),
        "poses": np.column_stack([rng.uniform(-2, 2, (n, 2)), rng.uniform(-7, 7, n)]),
        "eta_out": rng.uniform(-15, 15, (n, 2)), "theta": np.where(rng.random((n, 2)) < 0.3,
                                                                   rng.uniform(0.0, 1.2, (n, 2)), 1.0),
        "supply": rng.uniform(5.0, 7.5, n), "last_duty": rng.integers(-255, 256, (n, 2)).astype(np.int64),
        "int_e": rng.uniform(-1, 1, (n, 2)), "int_g": rng.uniform(-1, 1, (n, 2)),
        "prev_ref": rng.uniform(-15, 15, (n, 2)), "has_prev": rng.random(n) < 0.8,
        "mb_values": rng.uniform(-3, 3, (n, n, 2)),
        "mb_weight": np.where(rng.random((n, n)) < 0.7, np.where(rng.random((n, n)) < 0.5, 1.0,
                                                                  rng.uniform(0.0, 1.0, (n, n))), 0.0),
        "recv": np.arange(n, dtype=np.int64),
        "nb_cols": rng.integers(0, n, (n, deg)).astype(np.int64), "nb_w": rng.uniform(0.2, 1.5, (n, deg)),
        "nb_real": rng.random((n, deg)) < 0.8,
    }
    motor = cfg.robot.motor

    def wheel(f: np.ndarray) -> WheelMotor:  # a calibrated wheel, each constant ±20 % off nominal
        return WheelMotor(motor.drive_gain * f[0], motor.damping * f[1], motor.tau_coulomb * f[2],
                          motor.v_supply * f[3])

    f = rng.uniform(0.8, 1.2, (n, 2, 4))
    s["wheels"] = [WheelParams(wheel(f[k, 0]), wheel(f[k, 1])) if k % 2 else None for k in range(n)]
    s["wheel"] = wheel_table(n, motor, s["wheels"])
    expected = [_scalar_law(cfg, k, s) for k in range(n)]
    law = TeamLaw(lib, cfg, n)
    arrays = {k: np.ascontiguousarray(s[k]) for k in SLOTS if k in s}
    arrays["rows"] = np.arange(n, dtype=np.int64)
    out = law.run(s["t"], s["dt"], n, True, n, deg, arrays)
    got = np.concatenate([out, arrays["int_e"], arrays["int_g"]], axis=1)
    return bool((got.view(np.int64) == np.array(expected).view(np.int64)).all())
