"""``versions``: the firmware's protocol version, schema and build id match.

What "match" means (the protocol carries no more):

* the gateway: its READY names this host's protocol version and schema hash (the handshake
  refuses anything else), and its ``build_id`` is ``checks.build_id`` when the lab names one;
* a robot: the gateway reports a robot whose READY names another version or schema as
  ERROR(version_mismatch | schema_mismatch, ref_id 0x02, detail robot); such a report fails the
  robot.  A robot's build id travels in its radio READY, which the gateway does not relay, so
  it cannot be compared here (named in the PASS line).
"""

from __future__ import annotations

import protocol
from host.check.context import CheckContext
from host.check.result import GATEWAY, CheckResult

_MISMATCH = (protocol.ErrorCode.VERSION_MISMATCH, protocol.ErrorCode.SCHEMA_MISMATCH)


def gateway_line(ready: protocol.Ready, expected_build: int | None) -> CheckResult:
    why = (f"protocol v{ready.protocol_version}, schema 0x{ready.schema_hash:08X}, "
           f"build 0x{ready.build_id:08X}")
    if expected_build is not None and ready.build_id != expected_build:
        return CheckResult(GATEWAY, "versions", False, f"{why}, expected build 0x{expected_build:08X}",
                           "flash the gateway with that build (make -C firmware upload TARGET=gateway), "
                           "or set checks.build_id to the build you mean")
    return CheckResult(GATEWAY, "versions", True, why)


def check(ctx: CheckContext) -> list[CheckResult]:
    ready = ctx.drive.ready
    assert ready is not None  # the handshake succeeded
    out = [gateway_line(ready, ctx.cfg.expected_build)]
    for r in ctx.robots:
        rid = ctx.drive.radio_of[r]  # the gateway names a robot by its radio id
        bad = [e for e in ctx.drive.errors if e.ref_id == protocol.Ready.MSG_ID and e.detail == rid
               and e.code in _MISMATCH]
        if bad:
            what = protocol.ErrorCode(bad[0].code).name.lower()
            out.append(CheckResult(r, "versions", False,
                                   f"the gateway reports {what} for its READY",
                                   f"flash robot {r} with the firmware of this protocol "
                                   "(make -C firmware upload TARGET=robot)"))
        elif not ctx.heard(r):
            out.append(CheckResult(r, "versions", False, "not heard: its version is unknown",
                                   "see the answers check"))
        else:
            out.append(CheckResult(r, "versions", True,
                                   f"protocol v{protocol.PROTOCOL_VERSION}, no mismatch reported "
                                   "(the gateway does not relay a robot's build id)"))
    return out
