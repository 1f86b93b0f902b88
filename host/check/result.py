"""One check's verdict for one robot (or the gateway), printed as one line."""

from __future__ import annotations

from dataclasses import dataclass

#: the robot field of a verdict about the gateway itself
GATEWAY = -1


@dataclass(frozen=True)
class CheckResult:
    """``check`` for ``robot`` (GATEWAY for the gateway): passed or not, why, and the fix.

    ``gateway``: with several gateways (the lab file's ``gateways:``) the one it was checked
    through, e.g. "gateway 1" ("" with the one ``gateway:``: the lines are as they always were)."""

    robot: int
    check: str  # the family and item, e.g. "wheels.right"
    ok: bool
    why: str  # what was measured
    fix: str = ""  # what to do about a failure ("" when it passed)
    gateway: str = ""

    def line(self) -> str:
        if self.robot == GATEWAY:
            who = self.gateway or "gateway"
        else:
            who = f"robot {self.robot}" + (f" ({self.gateway})" if self.gateway else "")
        verdict = "PASS" if self.ok else "FAIL"
        text = f"{who:<9} {self.check:<16} {verdict}  {self.why}"
        return text if self.ok or not self.fix else f"{text} -- fix: {self.fix}"

    def as_dict(self) -> dict[str, object]:
        out: dict[str, object] = {"robot": None if self.robot == GATEWAY else self.robot,
                                  "check": self.check, "ok": self.ok, "why": self.why, "fix": self.fix}
        if self.gateway:
            out["gateway"] = self.gateway
        return out
