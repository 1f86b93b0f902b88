"""One convention of colours and line styles for every figure of ``daftc plot``.

- a robot has one colour in every figure (:func:`robot_colour`, by its id): its trajectory, its
  radio line, the label of its row;
- the hypotheses and the wheels: σ0 fault-free green, right (σR, θ̂R, ωR) blue, left (σL, θ̂L,
  ωL) orange; a reference is the same hue, darker and dashed;
- the events, drawn as vertical lines where time is the x axis (:data:`MARKS`): the fault's onset
  (ground truth, only when the run was on the emulator) black, solid; its detection red, dashed;
  an exclusion grey, dash-dot.  The robot colours avoid black, red and grey.
"""

from __future__ import annotations

from typing import Any

ROBOT_PALETTE = ("tab:purple", "tab:brown", "tab:cyan", "tab:olive", "tab:pink", "darkslateblue",
                 "goldenrod", "teal")
HYPOTHESES = (("σ0 fault-free", "tab:green"), ("σR right motor faulty", "tab:blue"),
              ("σL left motor faulty", "tab:orange"))
WHEEL = {"right": "tab:blue", "left": "tab:orange"}
WHEEL_REFERENCE = {"right": "navy", "left": "#a04000"}  # darker, drawn dashed

# what the vertical event lines look like, in every figure
MARKS: dict[str, dict[str, Any]] = {
    "onset": {"color": "black", "ls": "-", "lw": 1.3},
    "detected": {"color": "red", "ls": "--", "lw": 1.3},
    "excluded": {"color": "0.45", "ls": "-.", "lw": 1.3},
}
SETTLING = {"color": "0.85", "lw": 0}  # the shaded first second the summary leaves out


def robot_colour(robot: int) -> str:
    """The colour of robot ``robot`` in every figure."""
    return ROBOT_PALETTE[(int(robot) - 1) % len(ROBOT_PALETTE)]
