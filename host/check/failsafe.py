"""``failsafe``: each robot's failsafe trips on command loss: the robot stops, TELEMETRY shows it.

The drive runs both wheels at ``checks.spin_duty`` with a new COMMAND every tick
(``failsafe.drive``), then keeps sending that last COMMAND unchanged (``failsafe.hold``: same
seq, 1 s expiry), so the gateway keeps relaying it and the radio stays up, but the robot gets no
newer command.  Its failsafe must latch within its timeout (100 ms by default): the check wants
a TELEMETRY with the ``failsafe`` status bit and without ``motors_enabled`` within
``checks.max_failsafe_ms`` of the last new command (measured on the host: it includes the
sample's age, 20 ms on a clean link), and the encoders standing still in the last samples of the
hold.  Afterwards the drive sends commands without ENABLE (motors off).

A keyed team (host/check/drive.py): the hold resends the same sealed unit, which the robot refuses
as a replay; it still uplinks from that unit's slot every 100 ms, so the hold runs 300 ms longer
and the last 3 samples must stand still (fewer than 2 samples of the hold: not tested, failed).
"""

from __future__ import annotations

import protocol
from host.check.context import CheckContext
from host.check.result import CheckResult

FAILSAFE = int(protocol.TelemetryStatus.FAILSAFE)
MOTORS = int(protocol.TelemetryStatus.MOTORS_ENABLED)
STILL_SAMPLES = 5  # the last samples of the hold whose encoders must not change
#: authenticated (radio schedule v2): a robot uplinks from a refused (replayed) unit's slot only
#: every 100 ms, so the hold runs longer and its last 3 samples (>= 200 ms after the trip) count
STILL_SAMPLES_V2 = 3


def check(ctx: CheckContext) -> list[CheckResult]:
    out: list[CheckResult] = []
    limit = ctx.cfg.max_failsafe_ms
    for r in ctx.robots:
        log = ctx.log(r)
        drive = log.in_phase("failsafe.drive")
        hold = log.in_phase("failsafe.hold")
        t_last = log.hold_from
        if drive and not hold and t_last is not None:
            out.append(CheckResult(r, "failsafe", False,
                                   "no TELEMETRY while its last command was resent: the gateway did not "
                                   "relay the held command, so command loss could not be staged",
                                   "a lockstep emulator ticks only on new commands: use --clock lockstep "
                                   "against it, sim://, or the hardware"))
            continue
        if not drive or not hold or t_last is None:
            out.append(CheckResult(r, "failsafe", False, "no TELEMETRY during the test",
                                   "see the answers check"))
            continue
        moving = any(s.status & MOTORS for s in drive)
        tripped = next((s for s in hold if s.status & FAILSAFE and not s.status & MOTORS), None)
        tail = hold[-(STILL_SAMPLES_V2 if ctx.drive.authenticated else STILL_SAMPLES):]
        still = len(tail) >= 2 and len({(s.enc_left, s.enc_right) for s in tail}) == 1
        if not moving:
            out.append(CheckResult(r, "failsafe", False, "its motors never ran during the drive, so the "
                                   "failsafe could not be tested", "see the answers and wheels checks"))
        elif tripped is None:
            span = (hold[-1].t - t_last) * 1e3
            out.append(CheckResult(r, "failsafe", False,
                                   f"no failsafe {span:.0f} ms after the last new command: it kept "
                                   "its motors on",
                                   "the robot firmware's failsafe timeout (DAFTC_FAILSAFE_MS, 100 ms) "
                                   "is off or too long: rebuild and flash it"))
        else:
            ms = (tripped.t - t_last) * 1e3
            why = f"failsafe latched {ms:.0f} ms after the last new command"
            if ms > limit:
                out.append(CheckResult(r, "failsafe", False, f"{why}, later than {limit:g} ms",
                                       "the robot firmware's failsafe timeout (DAFTC_FAILSAFE_MS) is too "
                                       "long: rebuild and flash it with 100 ms"))
            elif not still:
                out.append(CheckResult(r, "failsafe", False, f"{why}, but its encoders still move",
                                       "the motor driver does not stop when its enable goes low: check its "
                                       "wiring"))
            else:
                out.append(CheckResult(r, "failsafe", True, f"{why}, wheels stopped"))
    return out
