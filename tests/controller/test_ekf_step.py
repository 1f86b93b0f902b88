"""Each filter of the bank against one step computed by hand from MODEL.md §4's equations.

The expected numbers are written out here from the equations (scalar formulas for f and F, the
textbook EKF update), not obtained from the code under test.  Both backends are checked.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from host.estimation.bank import BatchedBank, FilterpyBank
from host.estimation.config import EkfConfig

R_WHEEL, L_HALF = 0.033, 0.07
DT = 0.01


def hand_predict(j: int, z: np.ndarray, u: tuple[float, float],
                 d: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """x⁺ and F by hand: j = 0 fault-free, 1 right, 2 left; θ scales the drive part d of u; the gyro
    bias b (state 4) is a random walk."""
    x, y, phi, th, b = z
    ur, ul = u
    dr, dl = d
    if j == 1:
        ur_e, ul_e, um, sign = ur - (1 - th) * dr, ul, dr, 1.0
    elif j == 2:
        ur_e, ul_e, um, sign = ur, ul - (1 - th) * dl, dl, -1.0
    else:
        ur_e, ul_e, um, sign = ur, ul, 0.0, 0.0
    v = R_WHEEL / 2 * (ur_e + ul_e)
    w = R_WHEEL / (2 * L_HALF) * (ur_e - ul_e)
    xp = np.array([x + DT * v * math.cos(phi), y + DT * v * math.sin(phi), phi + DT * w,
                   th if j else 1.0, b])
    F = np.array([
        [1, 0, -DT * v * math.sin(phi), DT * R_WHEEL / 2 * math.cos(phi) * um, 0],
        [0, 1, DT * v * math.cos(phi), DT * R_WHEEL / 2 * math.sin(phi) * um, 0],
        [0, 0, 1, sign * DT * R_WHEEL / (2 * L_HALF) * um, 0],
        [0, 0, 0, 1, 0],
        [0, 0, 0, 0, 1],
    ])
    return xp, F


#: measured components: pose only (the paper), pose + wheels, every sensor, encoders and gyro alone
COMPOSITIONS = {"pose": (0, 1, 2), "pose+wheels": (0, 1, 2, 3, 4), "all": (0, 1, 2, 3, 4, 5),
                "no-pose": (3, 4, 5)}


@pytest.mark.parametrize("backend", [FilterpyBank, BatchedBank])
@pytest.mark.parametrize("comps", list(COMPOSITIONS))
@pytest.mark.parametrize("drive", [False, True])
def test_one_step_each_filter_matches_hand_computation(backend: type, comps: str, drive: bool) -> None:
    cfg = EkfConfig()
    used = COMPOSITIONS[comps]
    bank = backend(1, cfg, R_WHEEL, L_HALF)
    pose = np.array([0.4, -0.2, 3.1])
    bank.initialise(0, pose)
    # give the two fault filters a θ ≠ 1 so the θ column of F matters, and every filter a gyro bias
    theta0 = {0: 1.0, 1: 0.7, 2: 0.55}
    bias0 = 0.003
    states = bank.states().copy()
    for j in (1, 2):
        states[0, j, 3] = theta0[j]
    states[0, :, 4] = bias0
    if isinstance(bank, BatchedBank):
        bank.X[:] = states
    else:
        for j in range(3):
            bank.filters[0][j].x[3, 0] = theta0[j]
            bank.filters[0][j].x[4, 0] = bias0
    u = np.array([[8.0, 6.5]])
    d = np.array([[8.3, 6.9]]) if drive else None  # drive parts (the friction share is u − d)
    bank.predict(u, DT, np.array([0]), d)
    u_end = np.array([[7.5, 6.0]])
    d_end = np.array([[7.8, 6.35]]) if drive else None
    u_g = np.array([[7.3, 6.1]])  # the input at the gyro's sample
    d_g = np.array([[7.6, 6.4]]) if drive else None
    y_all = np.array([0.41, -0.195, -3.13, 5.1, 6.2, 0.35])
    y = np.full((1, 6), np.nan)
    y[0, list(used)] = y_all[list(used)]
    r_diag = np.array([[cfg.r_xy, cfg.r_xy * 1.5, cfg.r_phi, cfg.r_wheel, cfg.r_wheel * 2, cfg.r_gyro]])
    loglik = bank.update(y, u_end, u_g, np.array([0]), r_diag, d_end, d_g)
    dd = (8.3, 6.9) if drive else (8.0, 6.5)
    de = (7.8, 6.35) if drive else (7.5, 6.0)
    dg = (7.6, 6.4) if drive else (7.3, 6.1)
    g = R_WHEEL / (2 * L_HALF)

    P0 = np.zeros((5, 5))
    P0[0, 0] = P0[1, 1] = cfg.r_xy
    P0[2, 2] = cfg.r_phi
    P0[4, 4] = cfg.p0_bias
    R = np.diag(r_diag[0, list(used)])
    for j in range(3):
        P = P0.copy()
        P[3, 3] = cfg.p0_theta if j else 0.0
        Q = np.diag([cfg.q_pose] * 3 + [cfg.q_theta if j else 0.0, cfg.q_bias])
        z0 = np.array([*pose, theta0[j], bias0])
        xp, F = hand_predict(j, z0, (8.0, 6.5), dd)
        Pp = F @ P @ F.T + Q
        # measurement model by hand, all six rows, then the measured ones picked
        th, b = xp[3], xp[4]
        ur_w = 7.5 - (1 - th) * de[0] * (j == 1)
        ul_w = 6.0 - (1 - th) * de[1] * (j == 2)
        ur_g = 7.3 - (1 - th) * dg[0] * (j == 1)
        ul_g = 6.1 - (1 - th) * dg[1] * (j == 2)
        h6 = np.array([xp[0], xp[1], xp[2], ur_w, ul_w, g * (ur_g - ul_g) + b])
        H6 = np.zeros((6, 5))
        H6[:3, :3] = np.eye(3)
        H6[5, 4] = 1.0
        if j == 1:
            H6[3, 3] = de[0]
            H6[5, 3] = g * dg[0]
        if j == 2:
            H6[4, 3] = de[1]
            H6[5, 3] = -g * dg[1]
        h, H = h6[list(used)], H6[list(used)]
        r = y[0, list(used)] - h
        if 2 in used:
            r[2] = (r[2] + math.pi) % (2 * math.pi) - math.pi  # heading wrap: −3.13 − 3.1… → small
        S = H @ Pp @ H.T + R
        K = Pp @ H.T @ np.linalg.inv(S)
        x_post = xp + K @ r
        P_post = (np.eye(5) - K @ H) @ Pp
        ll = -0.5 * (r @ np.linalg.solve(S, r) + math.log(np.linalg.det(S)) + len(r) * math.log(2 * math.pi))
        got_x = bank.states()[0, j].copy()
        got_x[2] = (got_x[2] - x_post[2] + math.pi) % (2 * math.pi) - math.pi + x_post[2]
        if j:
            x_post[3] = min(max(x_post[3], cfg.theta_min), cfg.theta_max)
        np.testing.assert_allclose(got_x, x_post, rtol=0, atol=1e-12)
        np.testing.assert_allclose(bank.covariances()[0, j], P_post, rtol=1e-9, atol=1e-15)
        assert loglik[0, j] == pytest.approx(ll, rel=1e-10)
        # the consistency record: Σ ν²/S over the scalar steps is the joint NIS rᵀ S⁻¹ r
        nis = np.nansum(bank.innov[0, j] ** 2 / bank.var[0, j])
        assert nis == pytest.approx(r @ np.linalg.solve(S, r), rel=1e-9)
        assert np.isnan(bank.innov[0, j, [c for c in range(6) if c not in used]]).all()
        if 2 in used:
            assert abs(r[2]) < 0.1  # the wrap mattered: the raw difference was about −6.2 rad


def test_fault_free_theta_stays_exactly_one() -> None:
    bank = BatchedBank(2, EkfConfig(), R_WHEEL, L_HALF)
    for i in range(2):
        bank.initialise(i, np.zeros(3))
    rng = np.random.default_rng(3)
    r = np.tile(np.array([1e-4, 1e-4, 1e-4, 1e-2, 1e-2, 1e-4]), (2, 1))
    for _ in range(200):
        bank.predict(rng.uniform(-8, 8, (2, 2)), DT, np.array([0, 1]))
        u = rng.uniform(-8, 8, (2, 2))
        bank.update(rng.normal(0, 0.1, (2, 6)), u, u, np.array([0, 1]), r)
    assert np.all(bank.states()[:, 0, 3] == 1.0)
    assert np.all(bank.covariances()[:, 0, 3, :] == 0.0)
