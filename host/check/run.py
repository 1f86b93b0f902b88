"""Run the selected check families over one gateway session and collect their verdicts."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

from host.check import answers, battery, failsafe, imu, versions, wheels
from host.check.config import FAMILIES
from host.check.context import CheckContext
from host.check.drive import CheckDrive
from host.check.result import GATEWAY, CheckResult
from host.config import LabConfig
from host.gateways import refuse_gateways
from host.link.errors import IncompatibleGatewayError, LinkError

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


def run_checks(lab: LabConfig, port: str, families: Iterable[str] = FAMILIES,
               clock: str = "auto", raise_unreachable: bool = False) -> CheckReport:
    """The verdicts of ``families`` (in FAMILIES order) on every robot of ``lab`` through ``port``.

    A gateway that cannot be reached or speaks another protocol is one failed verdict (the
    gateway's ``answers`` or ``versions``), never an exception, unless ``raise_unreachable``
    (daftc run: a gateway that is not there fails the start as it always did, with the same
    error); wheels spin only when ``wheels`` or ``failsafe`` is selected.
    """
    refuse_gateways(lab.gateways, "daftc check")  # one gateway per check run (host/gateways.py)
    wanted = tuple(f for f in FAMILIES if f in set(families))
    report = CheckReport(families=wanted)
    cfg = lab.checks
    try:
        drive = CheckDrive(lab, port, clock)
    except LinkError as exc:
        if raise_unreachable:
            raise
        report.results.append(CheckResult(GATEWAY, "answers", False, str(exc),
                                          "check gateway.port (or --port) and that the gateway is "
                                          "plugged in"))
        return report
    ok = False
    try:
        try:
            drive.open()
        except IncompatibleGatewayError as exc:
            report.results.append(CheckResult(GATEWAY, "versions", False, str(exc),
                                              "flash the gateway with this host's firmware "
                                              "(make -C firmware upload TARGET=gateway)"))
            return report
        except LinkError as exc:
            if raise_unreachable:
                raise
            report.results.append(CheckResult(GATEWAY, "answers", False, str(exc),
                                              "is the gateway flashed, powered and on this port?"))
            return report
        period = lab.loop.period_s
        rest = _ticks(REST_S, period)
        drive.phase("rest", rest, {})
        if "wheels" in wanted:
            duty = round(cfg.spin_duty * 255)
            for w, d in (("right", (0, duty)), ("left", (duty, 0))):
                drive.phase(f"spin.{w}", _ticks(cfg.spin_s, period), dict.fromkeys(lab.robots, d))
                drive.phase(f"settle.{w}", _ticks(SETTLE_S, period), {})
        if "failsafe" in wanted and drive.stream_lockstep:
            wanted = tuple(f for f in wanted if f != "failsafe")
            report.results.extend(CheckResult(
                r, "failsafe", False, "cannot be tested against a lockstep stream gateway (it ticks only on "
                "new commands, so command loss stops its clock too)",
                "run daftc check on sim://, against daftc sim --realtime, or on the hardware (--clock wall)")
                for r in lab.robots)
        if "failsafe" in wanted:
            duty = round(cfg.spin_duty * 255)
            drive.phase("failsafe.drive", _ticks(FAILSAFE_DRIVE_S, period),
                        dict.fromkeys(lab.robots, (duty, duty)))
            drive.phase("failsafe.hold", _ticks(cfg.max_failsafe_ms / 1e3, period) + 10, {}, hold=True)
            drive.phase("failsafe.stop", _ticks(FAILSAFE_STOP_S, period), {}, enable=False)
        ctx = CheckContext(lab, cfg, drive, rest)
        for fam in wanted:
            report.results.extend(_CHECKS[fam](ctx))
        ok = True
    except LinkError as exc:
        if raise_unreachable and drive.ready is None:
            raise  # the handshake's own error (no gateway): the start fails as it always did
        report.results.append(CheckResult(GATEWAY, "answers", False,
                                          f"the link failed during the checks: {exc}",
                                          "check the gateway's USB cable and power"))
    finally:
        drive.close(estop=not ok)
    return report
