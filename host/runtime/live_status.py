"""The mission's live status line (``daftc run`` and ``daftc demo`` redraw it once a second and
at once when the link or a robot's reachability changes).

    "  5.1/60 s  LINK LOST 0.1 s, reconnects 0, serial errors 0 in/0 out | R1 link -- P(f) 0.00 ..."

The head says the gateway link (``link up``, ``LINK LOST`` with how long since the gateway was last
heard (with several gateways: ``2 of 4 gateways LOST``), ``link re-arming`` after a reconnect),
the reconnects, and the serial errors so far (bad frames the host received / bad frames the gateway
reported receiving).  Then one part per robot: its radio exchanges acknowledged (``--`` while the
link is lost), P(fault), ζ̂ and its state (``healthy``, ``partial``, ``severe``, ``EXCL`` for a fault
exclusion, ``UNREACHABLE`` for no TELEMETRY).
"""

from __future__ import annotations

from collections.abc import Mapping

import protocol
from host.runtime.link_policy import LinkWatch
from host.runtime.mission_record import RobotRecord
from host.team.controller import RobotDiagnostics


def status_text(
    t: float,
    duration: float,
    link: LinkWatch,
    reconnects: int,
    serial_errors: tuple[int, int],
    records: Mapping[int, RobotRecord],
    diagnostics: Mapping[int, RobotDiagnostics],
    link_stats: Mapping[int, protocol.LinkStats],
    unreachable: set[int],
    gateways_lost: tuple[int, int] | None = None,
) -> str:
    """The status line at mission time ``t``: the head, then " | " and one part per robot."""
    parts = []
    for r, rec in records.items():
        d = diagnostics.get(r)
        pf = d.diagnosis.p_fault if d else 0.0
        ls = link_stats.get(r)
        q = f"{100 * ls.acked / ls.sent:.0f}%" if ls and ls.sent and link.up else "--"
        state = "UNREACHABLE" if r in unreachable else "EXCL" if rec.excluded else rec.severity
        z = f"{rec.zeta_hat:.2f}" if rec.zeta_hat is not None else "-"
        parts.append(f"R{r} link {q} P(f) {pf:.2f} zeta {z} {state}")
    if gateways_lost is not None and gateways_lost[0]:  # several gateways: (lost, of)
        state = f"{gateways_lost[0]} of {gateways_lost[1]} gateways LOST"
    elif not link.up:
        state = f"LINK LOST {t - link.losses[-1].last_heard_s:.1f} s"
    elif link.rearming:
        state = "link re-arming"
    else:
        state = "link up"
    host_err, gw_err = serial_errors
    head = (f"{t:6.1f}/{duration:g} s  {state}, reconnects {reconnects}, "
            f"serial errors {host_err} in/{gw_err} out")
    return head + " | " + " | ".join(parts)
