"""Multi-gateway scenarios (sim_robot/multi.py) and ``sim://NAME?gateway=K`` (host/link/inprocess.py):
the shipped ones load, mistakes name the file, the line and the key, the ports of one scenario share
its gateways, a reopen resets the same gateway, an unplugged port fails as a vanished device."""

from __future__ import annotations

import pytest

from host.link import open_transport
from host.link.errors import LinkLostError, TransportError
from sim_robot.errors import ScenarioError
from sim_robot.multi import SEED_STRIDE, load_multi, parse_multi, world

GOOD = """name: t
seed: 3
gateways:
  - channel: 70
    robots:
      - {id: 40, radio_id: 0, pose: [0, 0, 0]}
      - {id: 41, radio_id: 1}
  - channel: 75
    robots:
      - {id: 5}
faults:
  - {robot: 41, wheel: left, kind: dead, at: 1.0}
"""


def test_the_shipped_four_gateways_is_64_robots_on_4_of_16() -> None:
    m = load_multi("four_gateways")
    assert m.team == list(range(1, 65))
    assert [p.channel for p in m.parts] == [70, 75, 80, 85]
    assert [p.radio_ids for p in m.parts] == [tuple(range(16))] * 4
    assert m.parts[3].radio_of()[64] == 15


def test_a_part_is_a_scenario_by_radio_id_with_its_faults_and_its_own_seed() -> None:
    m = parse_multi(GOOD, "t.yaml")
    p0, p1 = m.parts
    assert [r.address for r in p0.scenario.robots] == [0, 1] and p0.team_ids == (40, 41)
    assert [r.address for r in p1.scenario.robots] == [5]
    (fault,) = p0.scenario.faults.faults
    assert (fault.robot, fault.kind, fault.wheel) == (1, "dead", "left")  # team 41 = radio 1
    assert not p1.scenario.faults.faults
    assert (p0.scenario.seed, p1.scenario.seed) == (3, 3 + SEED_STRIDE)


@pytest.mark.parametrize(("old", "new", "key", "line"), [
    ("      - {id: 41, radio_id: 1}", "      - {id: 41, radio_id: 0}", "gateways[0].robots[1].radio_id", 7),
    ("  - channel: 75", "  - channel: 70", "gateways[1].channel", 8),
    ("      - {id: 5}", "      - {id: 40}", "gateways[1].robots[0].id", 10),
    ("      - {id: 5}", "      - {id: 50}", "gateways[1].robots[0].id", 10),
    ("  - {robot: 41,", "  - {robot: 42,", "faults[0].robot", 12),
    ("  - channel: 75", "  - channel: 126", "gateways[1].channel", 8),
    ("  - channel: 75", "  - chanel: 75", "gateways[1].chanel", 8),
])
def test_a_bad_multi_scenario_names_the_key_and_its_line(old: str, new: str, key: str, line: int) -> None:
    text = GOOD.replace(old, new, 1)
    assert text != GOOD
    with pytest.raises(ScenarioError) as exc:
        parse_multi(text, "t.yaml")
    assert (exc.value.key, exc.value.line) == (key, line), str(exc.value)  # type: ignore[attr-defined]


def test_a_bad_robot_section_is_reported_with_its_gateway() -> None:
    with pytest.raises(ScenarioError, match=r"gateways\[0\].*link"):
        parse_multi(GOOD.replace("radio_id: 1}", "radio_id: 1, link: {loss: 2.0}}"), "t.yaml")


def test_ports_of_one_scenario_share_its_gateways_and_a_reopen_resets_the_same_one() -> None:
    a = open_transport("sim://two_gateways?gateway=0")
    b = open_transport("sim://two_gateways?gateway=1")
    try:
        w = world("two_gateways")
        assert a.gateway is w.gateways[0] and b.gateway is w.gateways[1]  # type: ignore[attr-defined]
        a.advance_to(0.5)  # type: ignore[attr-defined]
        b.advance_to(0.5)  # type: ignore[attr-defined]
        assert a.read(0.0)  # its READY at boot
        assert a.read(0.0) == b""  # no team: nothing more
        a.close()
        again = open_transport("sim://two_gateways?gateway=0")
        assert again.gateway is w.gateways[0] and w.opened == [2, 1]  # type: ignore[attr-defined]
        assert w.gateways[0].now_us == 500_000  # the same gateway, its time went on
        from protocol import FrameDecoder, Ready

        (ready,) = FrameDecoder().feed(again.read(0.0))  # reset by the open: READY again
        assert isinstance(ready, Ready)
        again.close()
        b.close()
        stays = open_transport("sim://two_gateways?gateway=1")  # every port closed: the same world
        assert stays.gateway is w.gateways[1]  # type: ignore[attr-defined]
        stays.close()
    finally:
        a.close()
        b.close()
        b.release()  # type: ignore[attr-defined]  # the run is over (a mission does it at its end)
    fresh = open_transport("sim://two_gateways?gateway=0")  # released: a new world
    assert fresh.gateway.now_us == 0  # type: ignore[attr-defined]
    fresh.close()
    fresh.release()  # type: ignore[attr-defined]


def test_an_unplugged_port_fails_reads_writes_and_opens_until_plugged_back() -> None:
    w = world("two_gateways")
    w.unplug(1, 0.2, 0.4)
    t = open_transport("sim://two_gateways?gateway=1")
    keep = open_transport("sim://two_gateways?gateway=0")
    try:
        t.read(0.0)
        t.advance_to(0.25)  # type: ignore[attr-defined]
        with pytest.raises(LinkLostError, match="unplugged"):
            t.read(0.0)
        with pytest.raises(LinkLostError, match="unplugged"):
            t.write(b"\x00")
        t.close()
        with pytest.raises(TransportError, match="unplugged"):
            open_transport("sim://two_gateways?gateway=1")
        keep.advance_to(0.3)  # type: ignore[attr-defined]
        w.gateways[1].advance_to(400_000)  # the gateway itself runs on without its port
        back = open_transport("sim://two_gateways?gateway=1")
        back.write(b"\x00")
        back.close()
    finally:
        t.close()
        keep.close()
        w.release()


@pytest.mark.parametrize(("url", "words"), [
    ("sim://two_gateways?gateway=x", "gateway must be an integer"),
    ("sim://two_gateways?gateway=2", "gateway 2 does not exist"),
    ("sim://nonesuch?gateway=0", "not a shipped multi-gateway scenario"),
])
def test_bad_gateway_urls_are_clear(url: str, words: str) -> None:
    with pytest.raises(TransportError, match=words):
        open_transport(url)
