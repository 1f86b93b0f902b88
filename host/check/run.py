"""Run the selected check families over each gateway's session and collect their verdicts."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path

from host.check import answers, battery, failsafe, imu, keys, versions, wheels
from host.check.config import FAMILIES
from host.check.context import CheckContext
from host.check.drive import AuthFor, CheckDrive, GatewayTarget
from host.check.keys import key_file_verdicts
from host.check.result import GATEWAY, CheckResult
from host.config import LabConfig
from host.link import Transport
from host.link.errors import AuthError, IncompatibleGatewayError, LinkError
from host.link.secure import UnitAuth, unit_auth_for
from host.runtime.gateway_auth import TeamKeyStore
from host.runtime.gateway_link import gateway_plan

REST_S = 0.6  # the rest window
SETTLE_S = 0.3  # after a spin, for the wheel to stop
FAILSAFE_DRIVE_S = 0.2
FAILSAFE_STOP_S = 0.05

_CHECKS = {"answers": answers.check, "versions": versions.check, "battery": battery.check,
           "imu": imu.check, "wheels": wheels.check, "failsafe": failsafe.check}


@dataclass
class CheckReport:
    results: list[CheckResult] = field(default_factory=list)
    families: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return bool(self.results) and all(r.ok for r in self.results)

    @property
    def failed(self) -> list[CheckResult]:
        return [r for r in self.results if not r.ok]

    def as_dict(self) -> dict[str, object]:
        return {"ok": self.ok, "families": list(self.families),
                "results": [r.as_dict() for r in self.results]}


def _ticks(seconds: float, period: float) -> int:
    return max(1, round(seconds / period))


def targets(lab: LabConfig, port: str) -> list[GatewayTarget]:
    """The gateways to check: the one ``gateway:`` on ``port``, or every ``gateways:`` entry."""
    if not lab.gateways:
        return [GatewayTarget(None, port, lab.gateway.radio.channel, tuple(lab.robots),
                              {r: r for r in lab.robots})]
    return [GatewayTarget(g, p, ch, tuple(robots), radio_of)
            for g, (p, ch, robots, radio_of) in enumerate(gateway_plan(lab, port))]


def _auth_for(key_file: Path | None) -> AuthFor:
    """The UnitAuth a gateway's checks drive with: the in-process emulator's keys when its robots
    are keyed, else the lab's key file (every reservation saved before use, as in the mission),
    else None (unauthenticated: v1)."""

    def auth_for(transport: Transport, target: GatewayTarget) -> UnitAuth | None:
        emulated = unit_auth_for(None, sorted(target.radio_of.values()), transport)
        if emulated is not None or key_file is None:
            return emulated
        return TeamKeyStore(key_file, list(target.robots)).unit_auth(target.radio_of)

    return auth_for


def run_checks(lab: LabConfig, port: str, families: Iterable[str] = FAMILIES,
               clock: str = "auto", raise_unreachable: bool = False,
               key_file: Path | None = None) -> CheckReport:
    """The verdicts of ``families`` (in FAMILIES order) on every robot of ``lab`` through ``port``
    (with a ``gateways:`` section: through each gateway in turn, its verdicts naming it).

    A gateway that cannot be reached or speaks another protocol is one failed verdict (the
    gateway's ``answers`` or ``versions``), never an exception, unless ``raise_unreachable``
    (daftc run: a gateway that is not there fails the start as it always did, with the same
    error); wheels spin only when ``wheels`` or ``failsafe`` is selected.  A keyed team
    (``key_file``: the lab's auth.keys, resolved; or an emulator with keyed robots) is driven
    through the authenticated path and gets an ``auth`` verdict per robot (host/check/keys.py).
    """
    wanted = tuple(f for f in FAMILIES if f in set(families))
    report = CheckReport(families=wanted)
    auth_for = _auth_for(key_file)
    for target in targets(lab, port):
        results = _check_gateway(lab, target, wanted, clock, raise_unreachable, auth_for, key_file)
        report.results.extend(replace(r, gateway=target.name) if target.name else r for r in results)
    return report


def _check_gateway(lab: LabConfig, target: GatewayTarget, wanted: tuple[str, ...], clock: str,
                   raise_unreachable: bool, auth_for: AuthFor, key_file: Path | None) -> list[CheckResult]:
    results: list[CheckResult] = []
    cfg = lab.checks
    robots = list(target.robots)
    try:
        drive = CheckDrive(lab, target.port, clock, target, auth_for)
    except AuthError as exc:  # before LinkError: an AuthError is one
        return key_file_verdicts(key_file, robots, exc)
    except LinkError as exc:
        if raise_unreachable:
            raise
        results.append(CheckResult(GATEWAY, "answers", False, str(exc),
                                   "check gateway.port (or --port) and that the gateway is "
                                   "plugged in" if target.index is None else
                                   f"check gateways[{target.index}].port and that the gateway is plugged in"))
        return results
    ok = False
    try:
        try:
            drive.open()
        except IncompatibleGatewayError as exc:
            results.append(CheckResult(GATEWAY, "versions", False, str(exc),
                                       "flash the gateway with this host's firmware "
                                       "(make -C firmware upload TARGET=gateway)"))
            return results
        except AuthError:
            raise
        except LinkError as exc:
            if raise_unreachable:
                raise
            results.append(CheckResult(GATEWAY, "answers", False, str(exc),
                                       "is the gateway flashed, powered and on this port?"))
            return results
        period = lab.loop.period_s
        rest = _ticks(REST_S, period)
        drive.phase("rest", rest, {})
        if "wheels" in wanted:
            duty = round(cfg.spin_duty * 255)
            for w, d in (("right", (0, duty)), ("left", (duty, 0))):
                drive.phase(f"spin.{w}", _ticks(cfg.spin_s, period), dict.fromkeys(robots, d))
                drive.phase(f"settle.{w}", _ticks(SETTLE_S, period), {})
        if "failsafe" in wanted and drive.stream_lockstep:
            wanted = tuple(f for f in wanted if f != "failsafe")
            results.extend(CheckResult(
                r, "failsafe", False, "cannot be tested against a lockstep stream gateway (it ticks only on "
                "new commands, so command loss stops its clock too)",
                "run daftc check on sim://, against daftc sim --realtime, or on the hardware (--clock wall)")
                for r in robots)
        if "failsafe" in wanted:
            duty = round(cfg.spin_duty * 255)
            drive.phase("failsafe.drive", _ticks(FAILSAFE_DRIVE_S, period),
                        dict.fromkeys(robots, (duty, duty)))
            drive.phase("failsafe.hold", _ticks(cfg.max_failsafe_ms / 1e3, period) + hold_extra(drive),
                        {}, hold=True)
            drive.phase("failsafe.stop", _ticks(FAILSAFE_STOP_S, period), {}, enable=False)
        ctx = CheckContext(lab, cfg, drive, rest)
        for fam in wanted:
            results.extend(_CHECKS[fam](ctx))
        results.extend(keys.check(ctx))
        ok = True
    except AuthError as exc:  # a seal that cannot be made (counter space, reservation)
        results.append(CheckResult(GATEWAY, "auth", False, str(exc), "see docs/security.md"))
    except LinkError as exc:
        if raise_unreachable and drive.ready is None:
            raise  # the handshake's own error (no gateway): the start fails as it always did
        results.append(CheckResult(GATEWAY, "answers", False,
                                   f"the link failed during the checks: {exc}",
                                   "check the gateway's USB cable and power"))
    finally:
        drive.close(estop=not ok)
    return results


def hold_extra(drive: CheckDrive) -> int:
    """Ticks the failsafe hold runs beyond ``checks.max_failsafe_ms``: 10; authenticated, 30 (a
    robot uplinks from a refused unit's slot only every 100 ms: enough samples of the stop)."""
    return 30 if drive.authenticated else 10
