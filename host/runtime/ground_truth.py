"""``/ground_truth/faults``: the faults the emulator injects, in mission time, for the figures.

Only a run on the emulator in this process (``sim://SCENARIO``, also behind ``hostile:``) knows
what really happened: its scenario's fault schedule.  The mission writes it once, at log time 0,
as::

    {"source": "emulator", "scenario": "partial_fault",
     "emulator_t_at_start_s": 0.03,        # the emulator's clock when the mission's t = 0
     "faults": [{"robot": 2, "wheel": "right", "kind": "loce",
                 "zeta": 0.4,              # ζ (loss of control effectiveness); 1.0 for dead,
                                           #   None for stuck (not a loss of effectiveness)
                 "onset_s": 19.97,         # mission time the fault starts (scenario ``at``
                                           #   minus emulator_t_at_start_s)
                 "at_s": 20.0,             # the scenario's ``at`` (emulator time)
                 "ramp_s": 0.0, "end_s": None, "duty": 0.0}]}

A scenario without faults gives ``"faults": []`` (known: nothing injected).  A real robot, a pty
or a socket (``daftc sim`` in another process, the firmware in simavr) gives no record: the
figures then say the onset is not known, and draw none.
"""

from __future__ import annotations

from typing import Any

TOPIC = "/ground_truth/faults"


def _emulator(transport: Any) -> tuple[Any, Any] | None:
    """The (scenario, gateway) of an in-process emulator behind ``transport`` (through wrappers
    that keep theirs in ``inner``), or None."""
    seen = 0
    while transport is not None and seen < 8:
        scenario, gateway = getattr(transport, "scenario", None), getattr(transport, "gateway", None)
        if scenario is not None and gateway is not None and hasattr(scenario, "faults"):
            return scenario, gateway
        transport = getattr(transport, "inner", None)
        seen += 1
    return None


def fault_schedule_record(scenario: Any, emulator_t_at_start_s: float) -> dict[str, Any]:
    """The record for ``scenario`` (a :class:`sim_robot.scenario.Scenario`) when the mission's
    t = 0 is the emulator's ``emulator_t_at_start_s``."""
    def mission_time(t: float) -> float:
        return round(float(t) - emulator_t_at_start_s, 9)

    faults = []
    for f in scenario.faults.faults:
        zeta = {"loce": float(f.loce), "dead": 1.0}.get(f.kind)
        faults.append({
            "robot": int(f.robot), "wheel": str(f.wheel), "kind": str(f.kind), "zeta": zeta,
            "onset_s": mission_time(f.start), "at_s": float(f.start), "ramp_s": float(f.ramp),
            "end_s": None if f.end is None else mission_time(f.end), "duty": float(f.duty),
        })
    return {"source": "emulator", "scenario": str(scenario.name),
            "emulator_t_at_start_s": emulator_t_at_start_s, "faults": faults}


def ground_truth(transport: Any) -> dict[str, Any] | None:
    """The record for the emulator behind ``transport`` at this moment (call it when the mission's
    t = 0 is now: after the handshake, before the first tick), or None without an emulator."""
    found = _emulator(transport)
    if found is None:
        return None
    scenario, gateway = found
    now_us = getattr(gateway, "now_us", None)
    if not isinstance(now_us, int):
        return None  # no clock to put the schedule in mission time: say nothing rather than something wrong
    return fault_schedule_record(scenario, now_us * 1e-6)
