"""The whole mission on the emulator: the paper's scenarios, lossy links, replay, resilience.

Everything runs in simulated lockstep time (in-process emulator), except the pty test,
which drives a separate ``daftc sim`` process whose lockstep gateway ticks when every
robot's COMMAND has arrived.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

import protocol
from host.cli_mission import DEMO_CONFIG
from host.config import parse_lab_config
from host.link import LinkLostError
from host.link.inprocess import InProcessTransport
from host.link.transport import BACKENDS
from host.replay import replay
from host.runtime.mission import Mission, MissionOptions
from sim_robot.spawn import SimProcess

TEXT = DEMO_CONFIG.read_text()
CFG = parse_lab_config(TEXT, str(DEMO_CONFIG))


def _run(port: str, duration: float | None = None, log: Path | None = None, **kw: Any) -> Mission:
    m = Mission(MissionOptions(CFG, port, config_text=TEXT, duration_s=duration, log_path=log, **kw))
    m.run()
    return m


def _robots(m: Mission) -> dict[int, dict[str, Any]]:
    return {r["id"]: r for r in m._summary(None)["robots"]}


@pytest.fixture(scope="module")
def partial(tmp_path_factory: pytest.TempPathFactory) -> tuple[Mission, Path]:
    log = tmp_path_factory.mktemp("partial") / "log.mcap"
    m = Mission(
        MissionOptions(CFG, "sim://partial_fault", config_text=TEXT, log_path=log, scenario="partial")
    )
    m.result = m.run()  # type: ignore[attr-defined]
    return m, log


def test_partial_fault_is_detected_isolated_and_accommodated(partial: tuple[Mission, Path]) -> None:
    m, _ = partial
    s = m.result.summary  # type: ignore[attr-defined]
    robots = {r["id"]: r for r in s["robots"]}
    r2 = robots[2]
    assert 20.0 < r2["fault_detected_at_s"] <= 20.2
    assert r2["isolated"] == "right"
    assert r2["zeta_hat"] == pytest.approx(0.40, abs=0.05)
    assert (r2["severity"], r2["excluded"]) == ("partial", False)
    for r in (1, 3, 4):  # the healthy robots raise no alarm
        assert robots[r]["fault_detected_at_s"] is None and robots[r]["severity"] == "healthy"
    assert s["completed"] and s["loop"]["ticks"] == 6000
    assert s["team"]["formation_error_max_m"] < 0.05  # the team stays in formation while slowed
    assert set(s) >= {"scenario", "completed", "robots", "team", "loop"}
    assert set(s["loop"]) >= {
        "ticks",
        "overruns",
        "tick_compute_p50_ms",
        "tick_compute_p99_ms",
        "telemetry_age_p99_ms",
    }


def test_partial_fault_slows_the_whole_team(partial: tuple[Mission, Path]) -> None:
    m, _ = partial
    for r in (1, 2, 3, 4):  # every robot's path clock runs at (1 - zeta) after the broadcast
        status = m.controller.diagnostics[r].status
        assert status is not None
        assert status.zeta_team == pytest.approx(0.40, abs=0.05)


def test_the_log_replays_bit_exactly(partial: tuple[Mission, Path]) -> None:
    _, log = partial
    result = replay(log)
    assert result.ticks == 6000 and result.compared > 100_000
    assert result.exact, result.mismatches
    assert sorted(result.tick_seconds) == list(range(6000))  # every tick's replayed controller time
    assert all(s > 0 for s in result.tick_seconds.values())


def test_severe_fault_excludes_robot_2_and_the_others_reform() -> None:
    m = _run("sim://severe_fault")
    s = m._summary(None)
    robots = {r["id"]: r for r in s["robots"]}
    assert robots[2]["excluded"] and robots[2]["isolated"] == "left" and robots[2]["severity"] == "severe"
    assert 25.0 < robots[2]["fault_detected_at_s"] <= 25.3
    assert robots[2]["zeta_hat"] > 0.65
    for r in (1, 3, 4):
        assert not robots[r]["excluded"] and robots[r]["severity"] == "healthy"
        status = m.controller.diagnostics[r].status
        assert status is not None and status.members == (1, 3, 4)
    assert s["completed"]
    assert m.formation_errors[-1] < 0.03  # re-formed by the end


@pytest.mark.parametrize("scenario", ["fault_free", "lossy_link"])
def test_no_false_alarm(scenario: str, tmp_path: Path) -> None:
    m = _run(f"sim://{scenario}", log=tmp_path / "log.mcap")
    robots = _robots(m)
    for r in robots.values():
        assert r["fault_detected_at_s"] is None and r["severity"] == "healthy" and not r["excluded"]
    if scenario == "lossy_link":
        assert sum(s.lost for s in m.link_stats.values()) > 1000  # the link really was lossy ...
        assert min(m.gated.values()) > 100  # ... and the estimator was told which ticks had no input
        assert min(m.gate.reinitialised.values()) > 10  # filters restarted after long gaps ...
        result = replay(tmp_path / "log.mcap")  # ... which the log records, so replay does the same
        assert result.ticks == 6000 and result.exact, result.mismatches


def test_same_seed_same_run() -> None:
    a = _run("sim://partial_fault?seed=5", duration=21.0)
    b = _run("sim://partial_fault?seed=5", duration=21.0)
    assert a._summary(None)["robots"] == b._summary(None)["robots"]
    assert a.formation_errors == b.formation_errors


def test_a_killed_host_leaves_the_robots_to_their_failsafe() -> None:
    m = Mission(MissionOptions(CFG, "sim://fault_free", config_text=TEXT, duration_s=2.0))
    m.session.handshake()
    for k in range(100):  # 1 s of normal driving ...
        m._tick(k, k * 0.01)
        m.clock.sleep_until((k + 1) * 0.01)  # type: ignore[attr-defined]
    gateway = m.transport.gateway  # type: ignore[attr-defined]
    assert all(any(gateway.robots[r].firmware.duties()) for r in (1, 2, 3, 4))
    # ... then the host dies: no ESTOP, no more commands.  Expiry and failsafe stop the motors.
    m.clock.sleep_until(1.0 + 0.09)  # type: ignore[attr-defined]
    m.clock.sleep_until(1.0 + 0.13)  # type: ignore[attr-defined]
    assert all(gateway.robots[r].firmware.duties() == (0.0, 0.0) for r in (1, 2, 3, 4))


class _Unpluggable(InProcessTransport):
    """sim:// whose USB cable is pulled between two ticks; reopening finds the same gateway."""

    shared: InProcessTransport | None = None
    pulled = False

    def __new__(cls, url: str, **kw: Any) -> Any:
        return object.__new__(cls)

    def __init__(self, url: str, **kw: Any) -> None:
        if _Unpluggable.shared is None:
            super().__init__(url.replace("unplug://", "sim://"))
            _Unpluggable.shared = self
        else:
            base = _Unpluggable.shared
            self.__dict__.update({k: v for k, v in base.__dict__.items() if k != "closed"})
            self.closed = False
            base.gateway.announce()  # the reopened port resets the Arduino: READY again

    def _write_internal(self, data: bytes) -> None:
        if _Unpluggable.pulled:
            raise LinkLostError(f"{self.url}: write failed: [Errno 5] Input/output error")
        super()._write_internal(data)

    def _close_internal(self) -> None:
        pass


def test_a_usb_disconnect_is_survived_and_the_robots_stop_meanwhile(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(BACKENDS, "unplug", _Unpluggable)
    _Unpluggable.shared, _Unpluggable.pulled = None, False
    resume = replace(CFG, gateway=replace(CFG.gateway, on_link_loss="resume"))
    m = Mission(
        MissionOptions(resume, "unplug://fault_free", config_text=TEXT, duration_s=4.0,
                       reconnect_interval_s=0.5)
    )
    gateway = m.transport.gateway  # type: ignore[attr-defined]
    original_tick = m._tick
    stopped_while_unplugged: list[bool] = []
    driving_again: list[bool] = []

    def tick(k: int, t: float) -> bool:
        _Unpluggable.pulled = 100 <= k < 160  # unplugged from 1.0 s to 1.6 s
        if k == 150:
            stopped_while_unplugged.append(
                all(gateway.robots[r].firmware.duties() == (0.0, 0.0) for r in (1, 2, 3, 4))
            )
        if k == 350:
            driving_again.append(all(any(gateway.robots[r].firmware.duties()) for r in (1, 2, 3, 4)))
        return original_tick(k, t)

    m._tick = tick  # type: ignore[method-assign]
    m.run()
    kinds = [e["kind"] for e in m.events]
    assert "link_lost" in kinds and "reconnected" in kinds and m.reconnects == 1
    assert stopped_while_unplugged == [True] and driving_again == [True]
    s = m._summary(None)
    assert m.completed and s["outcome"] == "degraded" and s["reasons"][0]["code"] == "link_lost"
    assert all(r["fault_detected_at_s"] is None for r in _robots(m).values())  # a gap is not a fault


def test_garbage_on_the_line_is_counted() -> None:
    m = Mission(MissionOptions(CFG, "sim://fault_free", config_text=TEXT, duration_s=0.5))
    m.session.handshake()
    gateway = m.transport.gateway  # type: ignore[attr-defined]
    gateway._write(b"\x55\xaa\x13garbage\x00" + bytes([0x05, 0x01, 0x02, 0x03, 0x00]))
    m.run()
    assert m.session.decoder.errors == 2
    assert m.completed


def test_the_mission_through_a_pty_against_a_separate_sim_process() -> None:
    with SimProcess("partial_fault", "pty") as sim:
        assert sim.endpoint.startswith("/dev/pts/")
        m = _run(sim.endpoint, duration=21.5, clock="lockstep")
        robots = _robots(m)
        assert m.mode == "lockstep" and m.stream_lockstep
        assert robots[2]["isolated"] == "right" and 20.0 < robots[2]["fault_detected_at_s"] <= 20.2
        assert robots[2]["zeta_hat"] == pytest.approx(0.40, abs=0.1)
        assert all(robots[r]["fault_detected_at_s"] is None for r in (1, 3, 4))
        assert m.session.decoder.errors == 0 and m.session.ready is not None
        assert m.session.ready.capabilities & protocol.Capabilities.EMULATED


def test_lockstep_runs_never_change_the_process_scheduling(monkeypatch: pytest.MonkeyPatch) -> None:
    import host.runtime.mission as mission_module

    def refuse(req: object) -> None:
        raise AssertionError("apply_realtime called in a lockstep run")

    monkeypatch.setattr(mission_module, "apply_realtime", refuse)
    text = TEXT.replace("loop:\n", "loop:\n  realtime: {priority: 50, lock_memory: true}\n", 1)
    cfg = parse_lab_config(text)
    assert cfg.loop.realtime.priority == 50
    m = Mission(MissionOptions(cfg, "sim://fault_free", config_text=text, duration_s=0.2))
    summary = m.run().summary
    assert summary["loop"]["ticks"] == 20
    assert summary["loop"]["realtime"] == {"priority": 0, "cpus": [], "memory_locked": False, "warnings": []}
