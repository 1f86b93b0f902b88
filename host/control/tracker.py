"""Kanayama's kinematic tracker and the inverse kinematics to wheel-speed references (docs/model.md §1).

Errors in the robot frame:  e_x = cos φ Δx + sin φ Δy,  e_y = −sin φ Δx + cos φ Δy,  e_φ = wrap(φ_r − φ)
    v = v_r cos e_φ + k_x e_x,   ω = ω_r + v_r (k_y e_y + k_φ sin e_φ)
(Kanayama, Kimura, Miyazaki, Noguchi 1990).  Then ω_R = (v + Lω)/r, ω_L = (v − Lω)/r, both scaled
down together if either exceeds the wheel-speed limit (the curvature is kept).
"""

from __future__ import annotations

import math

from host.control.config import TrackerConfig
from host.control.formation import RobotReference


def kanayama(ref: RobotReference, x: float, y: float, phi: float, cfg: TrackerConfig) -> tuple[float, float]:
    """(v, ω) commands tracking ref from the pose (x, y, φ)."""
    dx, dy = ref.x - x, ref.y - y
    c, s = math.cos(phi), math.sin(phi)
    ex = c * dx + s * dy
    ey = -s * dx + c * dy
    ephi = math.remainder(ref.phi - phi, 2 * math.pi)
    v = ref.v * math.cos(ephi) + cfg.k_x * ex
    w = ref.omega + ref.v * (cfg.k_y * ey + cfg.k_phi * math.sin(ephi))
    v = min(max(v, -cfg.v_max), cfg.v_max)
    return v, w


def wheel_speeds(v: float, w: float, r: float, L: float, limit: float) -> tuple[float, float]:
    """Inverse kinematics (ω_R, ω_L) with a common scale-down to |ω| ≤ limit."""
    wr, wl = (v + L * w) / r, (v - L * w) / r
    peak = max(abs(wr), abs(wl))
    if peak > limit:
        k = limit / peak
        wr, wl = wr * k, wl * k
    return wr, wl
