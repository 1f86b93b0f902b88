"""``auth``: a keyed team's robots hold the key file's keys (issue 15; docs/security.md).

Run on every check of a keyed team (the lab's ``auth.keys``, or an emulator whose robots are
keyed), whatever families are selected: the drive went through the authenticated path (v2,
sealed units, opened uplinks: host/check/drive.py), so each robot's uplinks say whether its key is
the host's.  A robot passes when at least one of its uplinks authenticated; it fails when uplinks
came and none authenticated (its EEPROM key is not the key file's: a robot with another key
refuses the host's units too, so it never moves), or when none came (see ``answers``).

Before any drive, a key file that cannot be used (missing, unreadable, mode not 0600) or that has
no key for a team robot fails ``auth`` naming the file or the robot (:func:`key_file_verdicts`).
No verdict ever holds key material.
"""

from __future__ import annotations

from pathlib import Path

from host.check.context import CheckContext
from host.check.result import GATEWAY, CheckResult
from host.link.errors import AuthError, KeyFileError
from host.link.secure import keys_file

REWRITE = ("compare `daftc keys list` with the robot, and write its EEPROM image again "
           "(daftc keys eeprom --rotate --robot {r}, then the avrdude command it prints)")


def check(ctx: CheckContext) -> list[CheckResult]:
    auth = ctx.drive.auth
    if auth is None:
        return []
    out: list[CheckResult] = []
    for r in ctx.robots:
        rid = ctx.drive.radio_of[r]
        c = auth.counters(rid)
        refused = c.bad_tag + c.replayed + c.too_short
        if c.opened:
            out.append(CheckResult(r, "auth", True, f"{c.opened} uplinks authenticated, {refused} refused"))
        elif refused:
            out.append(CheckResult(
                r, "auth", False, f"its {refused} uplinks all failed authentication: its key is not "
                "the key file's (it refuses the host's commands too)", REWRITE.format(r=r)))
        else:
            out.append(CheckResult(r, "auth", False, "no uplink came, so its key is not checked",
                                   "see the answers check"))
    return out


def key_file_verdicts(key_file: Path | None, robots: list[int], exc: AuthError) -> list[CheckResult]:
    """The failed ``auth`` verdicts for an AuthError raised before the drive: one per team robot
    without a key, else one naming the key file's problem (the message names the file, never a key)."""
    if key_file is not None:
        try:
            entries = keys_file().read_key_file(key_file)
        except KeyFileError as bad:
            return [CheckResult(GATEWAY, "auth", False, str(bad),
                                "fix the key file named (docs/security.md, daftc keys)")]
        missing = [r for r in robots if r not in entries]
        if missing:
            return [CheckResult(r, "auth", False, f"no key for robot {r} in {key_file}",
                                f"daftc keys rotate --robots {r} --file {key_file}, then write its EEPROM "
                                "(daftc keys eeprom)") for r in missing]
    return [CheckResult(GATEWAY, "auth", False, str(exc), "see docs/security.md")]
