"""The compiled estimator step (host/estimation/est_kernel.c) against its numpy reference.

The paper's mission both ways: the shipped demo configuration's controller (host/demo.yaml: the
all-sensor bank, adaptive noise, the 2-tick fusion horizon), robot 2's right motor losing 40 % at
20 s, in closed loop with sim_robot.physics and fed what host.runtime.odometry hands the controller.
Two controllers get the same measurements every tick; one runs FaultEstimator.step, input_variance,
predict_pose and the healthy-motor twin in numpy (the reference), the other compiled.  Every tick,
every state and output array of the estimator, every twin interval, every diagnosis and every
command must be equal to the last bit.  Then the
failure paths: the fallbacks (environment, a numpy bank, a failing self check, a first sample), the
self check catching a changed equation, hostile inputs (non-finite, overflowing, odd dtypes and
layouts) agreeing with the reference.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
from collections.abc import Iterator
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
import pytest

from host.config import load_lab_config
from host.estimation import est_kernel
from host.estimation.bank import BatchedBank
from host.estimation.estimator import RIGHT_WHEEL, FaultEstimator
from host.team.controller import Measurement, TeamController
from sim_robot.physics import RobotParams, RobotState, step_robot

DT = 0.01
DEMO = Path(__file__).resolve().parents[2] / "host" / "demo.yaml"


def _require_kernel() -> None:
    if est_kernel.load() is None or est_kernel.helpers() is None:
        pytest.fail("host/estimation/est_kernel.c did not build or failed its self check (is there a cc?)")


@contextlib.contextmanager
def _numpy_helpers() -> Iterator[None]:
    """input_variance and predict_pose run their numpy references inside the block."""
    saved = list(est_kernel._helpers)
    est_kernel._helpers[:] = [None]
    try:
        yield
    finally:
        est_kernel._helpers[:] = saved


def _assert_same_estimators(a: FaultEstimator, b: FaultEstimator, where: str) -> None:
    assert est_kernel._same(a, b), where
    for name in ("_sigma_out", "_pose_list", "_theta_list", "_zeta_list", "_detected_list", "_severe_list",
                 "_isolated_list", "_p_fault_list", "_initialised_list", "_measured_list", "_gap_list"):
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, np.ndarray):
            assert np.array_equal(x, y, equal_nan=True), f"{where}: {name}"
        else:  # lists: NaN where NaN (== on lists is identity-or-equal per element)
            assert np.array_equal(np.asarray(x, dtype=float), np.asarray(y, dtype=float), equal_nan=True), \
                f"{where}: {name}"
    if a.noise is not None and b.noise is not None:
        for name in ("r", "ready", "startup_done", "r_window", "samples", "gated", "invalid", "frozen", "_lo",
                     "_hi", "_seen"):
            assert np.array_equal(getattr(a.noise, name), getattr(b.noise, name), equal_nan=True), \
                f"{where}: noise.{name}"
        assert a.noise._seen_all == b.noise._seen_all and a.noise._ready_all == b.noise._ready_all, where


def test_the_papers_mission_gives_the_same_estimates_numpy_and_compiled() -> None:
    _require_kernel()
    cfg = load_lab_config(DEMO).controller
    ids = [1, 2, 3, 4]
    ref = TeamController(ids, cfg)
    ref.estimator._kernel = None  # the numpy reference ...
    ref.inputs._twin_lib = None  # ... and the numpy healthy-motor twin
    fast = TeamController(ids, cfg)
    assert fast.estimator.compiled and not ref.estimator.compiled and fast.inputs._twin_lib is not None
    params = RobotParams()
    rho = params.r / (2.0 * params.L)
    rng = np.random.default_rng(7)
    sd = np.sqrt([cfg.estimator.ekf.r_xy, cfg.estimator.ekf.r_xy, cfg.estimator.ekf.r_phi])
    states = {}
    for r in ids:
        x, y, phi = ref.estimator.initial_pose[ref.index[r]]
        states[r] = RobotState(float(x), float(y), float(phi), 0.0, 0.0)
    sent = {r: [(0.0, 0.0), (0.0, 0.0)] for r in ids}
    onset, ticks = 20.0, 2600
    zeta_seen = 0.0
    detected_at = None
    for k in range(ticks):
        t = (k + 1) * DT
        noise = rng.standard_normal((len(ids), 6))
        meas = {}
        for i, r in enumerate(ids):
            st, z = states[r], noise[i]
            meas[r] = Measurement(st.x + sd[0] * z[0], st.y + sd[1] * z[1], st.phi + sd[2] * z[2],
                                  st.omega_r + 0.05 * z[3], st.omega_l + 0.05 * z[4], t - DT,
                                  battery_voltage=6.0, applied_duty=sent[r][0],
                                  gyro_z=rho * (st.omega_r - st.omega_l) + 0.003 * z[5], pose_stamp=t - DT)
        if k in (700, 701, 702):  # a radio gap for robot 3: no sample, then a restart with unknown input
            meas[3] = None  # type: ignore[assignment]
        if k == 703:
            for ctl in (ref, fast):
                ctl.restart_filters(3)
        with _numpy_helpers():
            cmds_ref = ref.tick(meas, DT)
        cmds_fast = fast.tick(meas, DT)
        where = f"tick {k}"
        assert cmds_ref == cmds_fast, where
        _assert_same_estimators(ref.estimator, fast.estimator, where)
        assert np.array_equal(ref.poses_now, fast.poses_now), where
        assert ref.consistency() == fast.consistency(), where
        for iv_a, iv_b in zip(ref.inputs.window, fast.inputs.window, strict=True):
            for name in ("omega0", "mean", "end", "drive0", "drive_mean", "drive_end"):
                assert np.array_equal(getattr(iv_a, name), getattr(iv_b, name)), f"{where} twin {name}"
        for r in ids:
            a, b = ref.diagnostics[r].diagnosis, fast.diagnostics[r].diagnosis
            for f in fields(a):
                x, y = getattr(a, f.name), getattr(b, f.name)
                assert np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y, f"{where} {r} {f.name}"
        for r in ids:
            c = cmds_ref[r]
            duty = (c.duty_right / 255, c.duty_left / 255) if c.enable else (0.0, 0.0)
            sent[r] = [sent[r][1], duty]
            th_r = 0.6 if r == 2 and t >= onset else 1.0
            states[r] = step_robot(states[r], duty[0], duty[1], params, DT, th_r, 1.0)
        d2 = fast.diagnostics[2].diagnosis
        if d2.detected and detected_at is None:
            detected_at = t
        if d2.isolated == RIGHT_WHEEL:
            zeta_seen = d2.zeta
    # the kernel did the mission's ticks (all but the first samples and the noise start-up window)
    assert fast.estimator._kernel_ticks > 0.9 * ticks and ref.estimator._kernel_ticks == 0
    # and the mission did what the paper's does: the fault found on the right wheel soon, sized
    assert detected_at is not None and onset < detected_at < onset + 0.1
    assert 0.3 < zeta_seen < 0.5


def _estimators(compiled: bool, n: int = 4) -> tuple[FaultEstimator, FaultEstimator, object]:
    cfg = load_lab_config(DEMO).controller
    e = cfg.estimator
    e = replace(e, noise=replace(e.noise, startup_samples=10, startup_segments=2))
    return (FaultEstimator(n, e, cfg.robot.r, cfg.robot.L, compiled=False),
            FaultEstimator(n, e, cfg.robot.r, cfg.robot.L, compiled=compiled), cfg)


def _run(ref: FaultEstimator, fast: FaultEstimator, steps: int, r: float, L: float,
         mangle=None) -> None:  # type: ignore[no-untyped-def]
    for k, tick in enumerate(est_kernel._check_inputs(ref.n, steps, 5, r, L)):
        args = [tick["y"], tick["measured"], tick["u"], tick["u"], 0.01, tick["d"], tick["d"],
                0.98 * tick["u"], 0.98 * tick["d"], tick["rin"]]
        if mangle is not None:
            args = mangle(k, args)
        for est in (ref, fast):
            est.step(*[a.copy() if isinstance(a, np.ndarray) else a for a in args])
        _assert_same_estimators(ref, fast, f"step {k}")


def test_hostile_inputs_agree_with_the_reference() -> None:
    """Non-finite and overflowing measurements, a non-finite input variance, float32 and strided
    inputs, an int measured mask: both paths give the same (counted, never crashing) results.  (An
    overflowing innovation, 1e200 rad/s, makes the reference's probabilities NaN for good: both
    paths agree on that too; the protocol's range checks keep such values out upstream.)"""
    _require_kernel()
    ref, fast, cfg = _estimators(True)

    def mangle(k: int, args: list) -> list:  # type: ignore[type-arg]
        y = args[0]
        if k % 11 == 5:
            y[1, 0] = np.inf  # not finite: not measured
        if k == 120:
            y[0, 3] = 1e200  # ν² overflows: invalid for the noise adapter (and robot 0's filters are lost)
        if k in (130, 131) and args[9] is not None:  # a NaN input variance (all filters are lost then)
            args[9] = args[9].copy()
            args[9][..., 5] = np.nan
        if k % 5 == 1:
            args[0] = np.asfortranarray(y.astype(np.float32).astype(np.float64))  # another layout
            args[2] = args[2].astype(np.float32)  # another dtype
        if k % 7 == 2:
            args[1] = args[1].astype(np.int64)
        return args

    _run(ref, fast, 160, cfg.robot.r, cfg.robot.L, mangle)  # type: ignore[attr-defined]
    assert fast._kernel_ticks > 100
    assert fast.noise is not None and fast.noise.invalid.sum() > 0  # the overflow was counted


def test_arrays_replaced_by_a_caller_are_rebound() -> None:
    _require_kernel()
    ref, fast, cfg = _estimators(True)
    _run(ref, fast, 40, cfg.robot.r, cfg.robot.L)  # type: ignore[attr-defined]
    for est in (ref, fast):
        est.sigma = est.sigma.copy()
        est.bank.X = est.bank.X.copy()
    _run(ref, fast, 40, cfg.robot.r, cfg.robot.L)  # type: ignore[attr-defined]
    assert fast._kernel_ticks > 40


def test_a_first_sample_tick_runs_the_reference_and_the_kernel_changes_nothing_first() -> None:
    _require_kernel()
    ref, fast, cfg = _estimators(True)
    _run(ref, fast, 60, cfg.robot.r, cfg.robot.L)  # type: ignore[attr-defined]
    assert fast._kernel_ticks > 0
    fast.reset_robot(2)
    ref.reset_robot(2)
    before = {name: getattr(fast, name).copy() for name in ("gap_count", "sigma", "measured", "nis")}
    x_before = fast.bank.X.copy()
    y = np.zeros((4, 6))
    u = np.ones((4, 2))
    assert fast._kernel is not None
    got = fast._kernel.step(y, np.ones(4, dtype=bool), u, u, 0.01, u, u, u, u, None, fast.bank._q_ptr(0.01))
    assert got is None  # robot 2 must start its filters: the reference does this tick
    for name, value in before.items():
        assert np.array_equal(getattr(fast, name), value, equal_nan=True), name
    assert np.array_equal(fast.bank.X, x_before)
    n0 = fast._kernel_ticks
    _run(ref, fast, 30, cfg.robot.r, cfg.robot.L)  # type: ignore[attr-defined]
    assert fast._kernel_ticks > n0


def test_the_environment_and_a_numpy_bank_select_the_reference(monkeypatch: pytest.MonkeyPatch) -> None:
    _require_kernel()
    cfg = load_lab_config(DEMO).controller
    monkeypatch.setenv(est_kernel.ENV, "numpy")
    assert not FaultEstimator(2, cfg.estimator, cfg.robot.r, cfg.robot.L).compiled
    monkeypatch.delenv(est_kernel.ENV)
    assert FaultEstimator(2, cfg.estimator, cfg.robot.r, cfg.robot.L).compiled
    est = FaultEstimator(2, cfg.estimator, cfg.robot.r, cfg.robot.L, compiled=False)
    est.bank = BatchedBank(2, cfg.estimator.ekf, cfg.robot.r, cfg.robot.L)
    assert est_kernel.make_step_kernel(est) is None


def test_a_failing_self_check_runs_the_reference_with_a_warning(monkeypatch: pytest.MonkeyPatch,
                                                                 caplog: pytest.LogCaptureFixture) -> None:
    _require_kernel()
    cfg = load_lab_config(DEMO).controller
    other = replace(cfg.estimator, hypothesis=replace(cfg.estimator.hypothesis, detect_samples=4))
    monkeypatch.setattr(est_kernel, "self_check", lambda *a: False)
    monkeypatch.setattr(est_kernel, "_checked", {})
    with caplog.at_level(logging.WARNING, logger=est_kernel.__name__):
        est = FaultEstimator(2, other, cfg.robot.r, cfg.robot.L)
    assert not est.compiled
    assert "does not reproduce" in caplog.text


def test_the_self_check_passes_and_runs_the_kernel() -> None:
    _require_kernel()
    cfg = load_lab_config(DEMO).controller
    assert est_kernel.self_check(cfg.estimator, cfg.robot.r, cfg.robot.L)
    defaults = TeamController([1, 2]).cfg  # the built-in configuration (pose-only off, fixed noise etc.)
    assert est_kernel.self_check(defaults.estimator, defaults.robot.r, defaults.robot.L)
    fixed = replace(cfg.estimator, noise=replace(cfg.estimator.noise, mode="fixed"))
    assert est_kernel.self_check(fixed, cfg.robot.r, cfg.robot.L)


def test_no_compiler_gives_no_library(tmp_path: Path) -> None:
    assert est_kernel.build(tmp_path, compiler="false") is None
    assert not list(tmp_path.iterdir())  # nothing half-written left behind


def _planted_library(tmp_path: Path, old: str, new: str) -> ctypes.CDLL:
    """A copy of the kernel library with one line of est_kernel.c changed (old, found exactly once,
    becomes new), built in tmp_path and bound as the real one is (same layout)."""
    from host import ckernel
    from host.estimation import bank_kernel

    src = est_kernel.SOURCE.read_text()
    assert src.count(old) == 1
    bad = tmp_path / "est_kernel.c"
    bad.write_text(src.replace(old, new))
    path = ckernel.build("est_kernel", (bank_kernel.SOURCE, bad), est_kernel.FLAGS, tmp_path)
    assert path is not None
    lib = ckernel.open_library(path, est_kernel._bind)
    assert lib is not None
    return lib


def test_the_tables_match_the_c_layout() -> None:
    _require_kernel()
    lib = est_kernel.load()
    assert lib is not None
    assert lib.daftc_est_layout() == len(est_kernel.SLOTS) * 1000 + len(est_kernel.PARAMS)


@pytest.mark.parametrize(("old", "new"), [
    ("if (clear_run[b] >= recover_n) iso = 0;", "if (clear_run[b] > recover_n) iso = 0;"),
    ("const double tot = (post[0] + post[1]) + post[2];",
     "const double tot = post[0] + (post[1] + post[2]);"),
    ("severe_run[b] == severe_n ? zeta_out[b]", "severe_run[b] == severe_n + 1 ? zeta_out[b]"),
])
def test_the_self_check_catches_a_kernel_that_computes_something_else(
        old: str, new: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A changed equation (an off-by-one in recovery, another summation order, the severe hold a
    sample late) in a copy of est_kernel.c: the self check refuses it."""
    _require_kernel()
    lib = _planted_library(tmp_path, old, new)
    monkeypatch.setattr(est_kernel, "_loaded", lib)
    cfg = load_lab_config(DEMO).controller
    assert not est_kernel.self_check(cfg.estimator, cfg.robot.r, cfg.robot.L)


def test_the_array_outputs_are_the_diagnoses() -> None:
    _require_kernel()
    ref, fast, cfg = _estimators(True)
    _run(ref, fast, 120, cfg.robot.r, cfg.robot.L)  # type: ignore[attr-defined]
    for est in (ref, fast):
        diags = est.diagnoses()
        assert np.array_equal(est.probabilities, np.array([d.probabilities for d in diags]))
        assert np.array_equal(est.theta_hat, np.array([d.theta_hat for d in diags]))
        assert est.zeta.tolist() == [d.zeta for d in diags]
        assert est.detected.tolist() == [d.detected for d in diags]
        assert est.severe_confirmed.tolist() == [d.severe_confirmed for d in diags]
        assert est.isolated.tolist() == [d.isolated for d in diags]
        assert est.detected.any()  # the check inputs' faults were found


@pytest.mark.parametrize(("old", "new"), [
    ("if (fabs(drive[w]) <= tau_c && e * w0[2 * b + w] < 0.0) e = 0.0;", ""),  # no static friction stop
    ("const int moving = fabs(x0) > 1e-9;", "const int moving = fabs(x0) > 0.0;"),
    ("mean[2 * b + w] = np_clip(r[0][w], -wmax, wmax);", "mean[2 * b + w] = r[0][w];"),
])
def test_the_twin_check_catches_a_twin_that_computes_something_else(
        old: str, new: str, tmp_path: Path) -> None:
    from host.control.dynamics import WheelDynamics
    from host.control.motor_model import HealthyMotorTwin
    from host.team.config import TeamControllerConfig

    _require_kernel()
    cfg = TeamControllerConfig()
    twin = HealthyMotorTwin(3, cfg.robot.motor, WheelDynamics.from_config(cfg.robot))
    good = est_kernel.load()
    assert good is not None and est_kernel._twin_check(good, twin)
    lib = _planted_library(tmp_path, old, new)
    assert not est_kernel._twin_check(lib, twin)


def test_the_compiled_twin_runs_in_the_controller_and_the_per_wheel_twin_stays_numpy() -> None:
    from host.control.dynamics import WheelDynamics
    from host.control.motor_model import PerWheelMotorTwin
    from host.estimation.latency import DelayedInputs

    _require_kernel()
    ctl = TeamController([1, 2])
    assert ctl.inputs._twin_lib is not None
    cfg = ctl.cfg
    per_wheel = PerWheelMotorTwin(2, cfg.robot.motor, WheelDynamics.from_config(cfg.robot), [None, None])
    assert DelayedInputs(per_wheel, 2, 2)._twin_lib is None


def test_wrong_input_shapes_are_refused_before_anything_changes() -> None:
    """A (B, 2) input of the wrong size or an r_input of another shape (the compiled bank and step
    would read past the arrays): an EstimatorError naming it, on both paths, nothing changed."""
    from host.errors import EstimatorError

    _require_kernel()
    ref, fast, cfg = _estimators(True)
    _run(ref, fast, 60, cfg.robot.r, cfg.robot.L)  # type: ignore[attr-defined]
    n0 = fast._kernel_ticks
    y = np.zeros((4, 6))
    u = np.ones((4, 2))
    short = np.ones((3, 2))
    x0 = fast.bank.X.copy()
    for bad in ({"u_end": short}, {"d_end": short}, {"u_gyro": short}, {"d_mean": short},
                {"r_input": np.ones((4, 5))}, {"r_input": np.ones((3, 3, 6))}):
        args = {"u_end": u, "d_mean": u, "d_end": u, "u_gyro": u, "d_gyro": u, "r_input": None}
        args.update(bad)
        for est in (ref, fast):
            with pytest.raises(EstimatorError, match=next(iter(bad))):
                est.step(y, np.ones(4, dtype=bool), u, dt=0.01, **args)  # type: ignore[arg-type]
        _assert_same_estimators(ref, fast, f"bad {list(bad)}")
    assert fast._kernel_ticks == n0 and np.array_equal(fast.bank.X, x0)
