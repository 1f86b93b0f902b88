"""Where the safety filter sits in the team controller's tick: after every agent's SMC, before the
COMMANDs (host.team.controller calls :func:`safety_duties` once per tick, in
TeamController.tick right before _motor_commands; docs/safety.md §5).

The filter sees the whole team's rows at once (batched), but row i's result depends only on robot
i's own estimate and the states on the filter's board (host.control.safety_board), like the agents
themselves.  A robot whose duties the filter changed gets them in its WheelCommand (same enable),
its agent's duty rate limit continues from what was sent, and its SMC integrals are held for that
tick, as for a saturated wheel (docs/model.md §7): the SMC's reference did not change, and
integrating an error the filter causes would wind up.  Rows the filter leaves alone are not
touched at all (bit-exact commands and SMC state).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from host.control.batch import quantise_duty
from host.control.motor_model import DUTY_STEPS

if TYPE_CHECKING:
    from host.estimation.estimator import Diagnosis
    from host.team.controller import TeamController


def safety_duties(ctl: TeamController, duty: np.ndarray, enable: Sequence[bool], eta_out: np.ndarray,
                  theta: np.ndarray, statuses: Sequence[object | None], dt: float,
                  diags: Sequence[Diagnosis] | None = None) -> np.ndarray:
    """The same filter for a controller whose SMC duties arrive as one array (the batched agents):
    duty (B, 2) duty fractions in [−1, 1], enable (B,), eta_out (B, 2), theta (B, 2) θ̂ scale,
    statuses (B,) each row's AgentStatus (``reference`` None: not driven this tick), poses from
    ``ctl.poses_now`` (B, 3); diags (B,) this tick's diagnoses in row order (None: asked of the
    estimator row by row, the same values).  Returns duty fractions (B, 2): rows the filter leaves
    alone are the very rows given (so their quantised COMMANDs are bit-exact), a changed row is its
    integer duty / 255.  The caller holds the changed rows' SMC integrals
    (TeamController._hold_smc_integrals)."""
    filt = ctl.safety
    n = ctl.n
    active = np.array([bool(enable[k]) and st is not None and getattr(st, "reference", None) is not None
                       for k, st in enumerate(statuses)], dtype=bool)
    if diags is None:
        diags = [ctl.estimator.diagnosis(k) for k in range(n)]
    known = np.array([d.initialised for d in diags], dtype=bool)
    measured = np.array([d.measured for d in diags], dtype=bool)
    q = quantise_duty(np.asarray(duty))  # (B, 2) int64: clip(rint(duty · 255), −255, 255)
    out = filt.step(np.asarray(ctl.poses_now, dtype=float), np.asarray(eta_out, dtype=float), theta,
                    ctl.supply, q, active, active, known, measured, dt, ctl.t)
    if not filt.last.modified:
        return duty
    res = np.array(duty, dtype=float)
    rows = filt.last.modified
    res[rows] = out[rows] / DUTY_STEPS
    return res
