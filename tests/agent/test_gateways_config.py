"""The lab file's ``gateways:`` section (host/gateways.py): several gateways with their ports,
channels and robots; every mistake names the file, the line and the key; the pre-arm checks drive
each gateway of the section (the mission drives them together: tests/multigw)."""

from __future__ import annotations

import pytest

from host.cli_mission import DEMO_CONFIG
from host.config import parse_lab_config
from host.config_yaml import LabConfigError

BASE = DEMO_CONFIG.read_text()


def _gw(*entries: str) -> str:
    return "gateways:\n" + "".join(entries)


def _entry(port: str, channel: int, robots: str, radio_ids: str | None = None) -> str:
    extra = f"    radio_ids: {radio_ids}\n" if radio_ids is not None else ""
    return f"  - port: {port}\n    channel: {channel}\n    robots: {robots}\n{extra}"


def _replace_robots(text: str, robots: list[int]) -> str:
    return text.replace("robots: [1, 2, 3, 4]", f"robots: {robots}", 1)


def test_two_gateways_with_their_robots() -> None:
    cfg = parse_lab_config(_gw(_entry("sim://a", 76, "[1, 2]"), _entry("sim://b", 90, "[3, 4]")) + BASE)
    assert [(g.port, g.channel, g.robots) for g in cfg.gateways] == [("sim://a", 76, (1, 2)),
                                                                      ("sim://b", 90, (3, 4))]
    assert cfg.gateways[1].radio_id(4) == 4


def test_64_robots_on_4_gateways_of_16_with_radio_ids() -> None:
    team = list(range(1, 65))
    entries = [_entry(f"/dev/ttyUSB{g}", 70 + 5 * g, str(team[16 * g:16 * g + 16]), str(list(range(16))))
               for g in range(4)]
    cfg = parse_lab_config(_gw(*entries) + f"robots: {team}\n")  # the default formation: a polygon
    assert len(cfg.gateways) == 4 and sum(len(g.robots) for g in cfg.gateways) == 64
    assert cfg.gateways[3].radio_id(64) == 15


@pytest.mark.parametrize(("entries", "key", "line", "words"), [
    ((_entry("sim://a", 76, "[1, 2]"), _entry("sim://b", 76, "[3, 4]")), "gateways[1].channel", 6,
     "channel 76 is gateways[0]'s too"),
    ((_entry("sim://a", 76, "[1, 2]"), _entry("sim://a", 90, "[3, 4]")), "gateways[1].port", 5,
     "port too"),
    ((_entry("sim://a", 76, "[1, 2]"), _entry("sim://b", 90, "[3, 9]")), "gateways[1].robots[1]", 7,
     "robot 9 is not in the team"),
    ((_entry("sim://a", 76, "[1, 2, 3]"), _entry("sim://b", 90, "[3, 4]")), "gateways[1].robots[0]", 7,
     "already on gateways[0]"),
    ((_entry("sim://a", 76, "[1, 2]"), _entry("sim://b", 90, "[3]")), "gateways", 1,
     "robots [4] are on no gateway"),
    ((_entry("sim://a", 126, "[1, 2, 3, 4]"),), "gateways[0].channel", 3, "must lie in 0..125"),
    ((_entry("sim://a", 76, "[1, 2, 3, 4]", "[0, 1, 2]"),), "gateways[0].radio_ids", 5,
     "3 radio ids for 4 robots"),
    ((_entry("sim://a", 76, "[1, 2, 3, 4]", "[0, 1, 2, 32]"),), "gateways[0].radio_ids[3]", 5,
     "outside 0..31"),
    ((_entry("sim://a", 76, "[1, 2, 3, 4]", "[0, 1, 1, 2]"),), "gateways[0].radio_ids", 5,
     "must be distinct"),
    ((_entry(" ", 76, "[1, 2, 3, 4]"),), "gateways[0].port", 2, "is empty"),
])
def test_a_bad_gateways_section_names_file_line_and_key(entries: tuple[str, ...], key: str, line: int,
                                                        words: str) -> None:
    with pytest.raises(LabConfigError) as exc:
        parse_lab_config(_gw(*entries) + BASE, "lab.yaml")
    assert str(exc.value).startswith(f"lab.yaml:{line}: {key}: "), str(exc.value)
    assert words in str(exc.value)


def test_a_gateway_serves_at_most_16_robots() -> None:
    team = list(range(1, 18))
    with pytest.raises(LabConfigError, match=r"gateways\[0\]\.robots: 17 robots: a gateway serves at most"):
        parse_lab_config(_gw(_entry("sim://a", 76, str(team))) + f"robots: {team}\n", "lab.yaml")


def test_team_ids_beyond_31_need_gateways_and_radio_ids() -> None:
    with pytest.raises(LabConfigError, match=r"robots\[3\]: address 40 outside 0\.\.31"):
        parse_lab_config(_replace_robots(BASE, [1, 2, 3, 40]), "lab.yaml")
    with pytest.raises(LabConfigError, match=r"gateways\[0\]\.robots\[3\]: radio id 40 outside 0\.\.31 \("):
        parse_lab_config(_gw(_entry("sim://a", 76, "[1, 2, 3, 40]")) + _replace_robots(BASE, [1, 2, 3, 40]))


def test_the_pre_arm_checks_drive_each_gateway_of_the_section() -> None:
    # each gateway checked on its own port (tests/multigw/test_multi_checks.py has the failure paths)
    from host.check.run import run_checks

    text = _gw(_entry("sim://two_gateways?gateway=0", 76, "[1, 2]"),
               _entry("sim://two_gateways?gateway=1", 90, "[3, 4]", "[1, 2]")) + BASE
    report = run_checks(parse_lab_config(text), "", ["answers"])
    assert report.ok, [r.line() for r in report.failed]
    assert [(r.robot, r.gateway) for r in report.results if r.check == "answers"] == [
        (1, "gateway 0"), (2, "gateway 0"), (3, "gateway 1"), (4, "gateway 1")]
