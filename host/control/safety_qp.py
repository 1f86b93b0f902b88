"""The safety filter's QP: the closest wheel-speed pair to the nominal one that meets every constraint.

    minimise   ‖x − x₀‖²         x = (ω_R, ω_L), shape (2,); x₀ the nominal, shape (2,)
    subject to G x ≥ b           G shape (m, 2), b shape (m,): barrier and arena rows (docs/safety.md §3)
               lo ≤ x ≤ hi       lo, hi shape (2,): the wheel-speed envelope (capability)

Two variables, so the optimum has at most two active constraints with independent normals:
:func:`solve_closed_form` enumerates the projections of x₀ onto each constraint's line and the
intersections of each pair of lines, and keeps the cheapest feasible one (exact, no iteration).
:func:`solve_daqp` hands the same problem to DAQP (Arnström, Bemporad, Axehill 2022), a dual
active-set solver.  Both return None when the constraints have no common point; the caller then
takes :func:`least_violation`: the wheel speeds in the envelope whose worst row is violated by the
smallest distance (docs/safety.md §3).  bench/safety_qp.py measures both on the filter's problems.
"""

from __future__ import annotations

import itertools

import numpy as np

#: a constraint counts as met when it is violated by less than this (rad/s: far below one duty step)
FEAS_TOL = 1e-9


def _rows(G: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray
          ) -> list[tuple[float, float, float]]:
    """Every constraint as (g0, g1, b): g·x ≥ b, the envelope included."""
    rows = [(float(g[0]), float(g[1]), float(v)) for g, v in zip(G, b, strict=True)]
    rows += [(1.0, 0.0, float(lo[0])), (-1.0, 0.0, -float(hi[0])),
             (0.0, 1.0, float(lo[1])), (0.0, -1.0, -float(hi[1]))]
    return [r for r in rows if np.isfinite(r[2])]


def solve_closed_form(x0: np.ndarray, G: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray
                      ) -> np.ndarray | None:
    """The QP's solution, shape (2,), by enumerating the active sets (see the module docstring)."""
    rows = _rows(G, b, lo, hi)
    p0, p1 = float(x0[0]), float(x0[1])

    def feasible(x: float, y: float) -> bool:
        return all(g0 * x + g1 * y >= c - FEAS_TOL * (1.0 + abs(c)) for g0, g1, c in rows)

    if feasible(p0, p1):
        return np.array([p0, p1])
    cands: list[tuple[float, float, float]] = []  # (cost, x, y)
    for g0, g1, c in rows:
        nn = g0 * g0 + g1 * g1
        if nn <= 0.0:
            continue
        k = (c - g0 * p0 - g1 * p1) / nn
        if k > 0.0:  # only a violated row's line can hold the optimum of a single active constraint
            x, y = p0 + k * g0, p1 + k * g1
            cands.append(((x - p0) ** 2 + (y - p1) ** 2, x, y))
    for (a0, a1, c0), (d0, d1, c1) in itertools.combinations(rows, 2):
        det = a0 * d1 - a1 * d0
        if abs(det) < 1e-12 * (abs(a0) + abs(a1)) * (abs(d0) + abs(d1)):
            continue
        x = (c0 * d1 - a1 * c1) / det
        y = (a0 * c1 - c0 * d0) / det
        cands.append(((x - p0) ** 2 + (y - p1) ** 2, x, y))
    cands.sort()
    for _, x, y in cands:
        if feasible(x, y):
            return np.array([x, y])
    return None


_H = np.array([[2.0, 0.0], [0.0, 2.0]])  # ½ xᵀ H x = ‖x‖²
_SENSE = np.zeros(256, dtype=np.int32)  # every row an inequality (more rows than this: none in practice)


def solve_daqp(x0: np.ndarray, G: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray
               ) -> np.ndarray | None:
    """The QP's solution, shape (2,), by DAQP (½xᵀHx + fᵀx with H = 2I, f = −2x₀)."""
    import daqp  # imported here: only this solver needs it

    m = len(b)
    f = -2.0 * np.asarray(x0, dtype=float)
    A = np.ascontiguousarray(G, dtype=float).reshape(-1, 2)
    bu = np.empty(m + 2)
    bl = np.empty(m + 2)
    bu[:2], bu[2:] = hi, 1e30
    bl[:2], bl[2:] = lo, b
    x, _fval, flag, _info = daqp.solve(_H, f, A, bu, bl, _SENSE[: m + 2])
    if flag < 1:
        return None
    return np.asarray(x, dtype=float)


def least_violation(G: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The x in the box lo ≤ x ≤ hi, shape (2,), that maximises min_j (G_j x − b_j) / |G_j|: when no x
    meets every row, the one that misses the worst row by the least (a moving obstacle faster than
    the robot can flee: fleeing as well as it can beats stopping).  A 17 × 17 grid over the box,
    then a 17 × 17 grid over the best cell's neighbourhood: deterministic, about 1 % of the box."""
    norm = np.hypot(G[:, 0], G[:, 1])
    norm = np.where(norm > 0, norm, 1.0)
    Gn, bn = G / norm[:, None], b / norm  # (m, 2), (m,)
    a, c = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    best = 0.5 * (a + c)
    for _ in range(2):
        xs = np.linspace(a[0], c[0], 17)
        ys = np.linspace(a[1], c[1], 17)
        X, Y = np.meshgrid(xs, ys, indexing="ij")
        pts = np.stack([X.ravel(), Y.ravel()], axis=1)  # (289, 2)
        score = (pts @ Gn.T - bn).min(axis=1)  # (289,)
        best = pts[int(np.argmax(score))]
        step = (c - a) / 16.0
        a, c = np.maximum(best - step, lo), np.minimum(best + step, hi)
    return best


SOLVE = {"closed_form": solve_closed_form, "daqp": solve_daqp}
