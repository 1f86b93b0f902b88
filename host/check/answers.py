"""``answers``: every robot answers, with its link quality and round-trip time measured.

Link quality is the share of the gateway's radio exchanges with the robot that were
acknowledged over the rest window (LINK_STATS ``acked``/``sent`` differences; the share of ticks
that brought a TELEMETRY when fewer than two LINK_STATS came).  Round-trip time is, per COMMAND,
from the host's write to the first TELEMETRY naming its seq (TELEMETRY rides in the next
exchange's ACK, so a clean link at 100 Hz measures two ticks, 20 ms); the 90th percentile is
compared with ``checks.max_rtt_ms``.
"""

from __future__ import annotations

from host.check.context import CheckContext
from host.check.result import CheckResult


def _percentile(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, int(q * len(s)))]


def check(ctx: CheckContext) -> list[CheckResult]:
    out: list[CheckResult] = []
    cfg = ctx.cfg
    target = ctx.drive.target
    where = ("(gateway.radio: channel, address_base, addresses)" if target.index is None else
             f"(gateways[{target.index}].channel: {target.channel}; radio id {{rid}}; gateway.radio: "
             "address_base, addresses)")
    for r in ctx.robots:
        log = ctx.log(r)
        rest = log.in_phase("rest")
        if not rest:
            out.append(CheckResult(
                r, "answers", False, f"no TELEMETRY in {ctx.rest_ticks} ticks",
                "is it switched on, in range, and on the gateway's channel and address "
                + where.format(rid=ctx.drive.radio_of[r]) + "?"
                + (" (a keyed team: see its auth check)" if ctx.drive.auth is not None else "")))
            continue
        stats = [s for phase, s in log.link_stats if phase == "rest"]
        if len(stats) >= 2 and stats[-1].sent != stats[0].sent:
            sent = (stats[-1].sent - stats[0].sent) & 0xFFFFFFFF
            acked = (stats[-1].acked - stats[0].acked) & 0xFFFFFFFF
            quality = acked / sent
            how = f"{acked}/{sent} exchanges acked"
        else:
            quality = min(1.0, len(rest) / ctx.rest_ticks)
            how = f"{len(rest)} TELEMETRY in {ctx.rest_ticks} ticks"
        rtt_ms = _percentile(log.rtt_s, 0.9) * 1e3 if log.rtt_s else None
        rtt_text = f"round trip p90 {rtt_ms:.0f} ms" if rtt_ms is not None else "no TELEMETRY named a command"
        why = f"link {quality:.0%} ({how}), {rtt_text}"
        if quality < cfg.min_link_quality:
            out.append(CheckResult(r, "answers", False, f"{why}: below {cfg.min_link_quality:.0%}",
                                   "move it closer to the gateway, pick a quieter gateway.radio.channel, "
                                   "check its antenna and the nRF24's supply"))
        elif rtt_ms is None or rtt_ms > cfg.max_rtt_ms:
            out.append(CheckResult(r, "answers", False, f"{why}: above {cfg.max_rtt_ms:g} ms",
                                   "a slow link or a loaded host: check gateway.radio.retries and "
                                   "the serial adapter's latency (FTDI latency_timer 1 ms)"))
        else:
            out.append(CheckResult(r, "answers", True, why))
    return out
