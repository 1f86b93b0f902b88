"""The one ``gateway:`` section (no ``gateways:``) runs as before the several-gateway runtime: one
GatewayLink whose radio ids are the team ids, and the summary, the reasons, the events and the run
log's records keep their exact shape (checked against main's: the same bytes but for the load-
dependent slow_tick events; here the shape, which any change would break)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from host.cli_mission import DEMO_CONFIG
from host.config import parse_lab_config
from host.runtime.mission import Mission, MissionOptions
from host.runtime.runlog import RunLogReader
from tests.runtime.link_faults import install

TEXT = DEMO_CONFIG.read_text()
CFG = parse_lab_config(TEXT, str(DEMO_CONFIG))
RESUME = replace(CFG, gateway=replace(CFG.gateway, on_link_loss="resume"))
LINK_KEYS = ["serial_errors", "serial_errors_at_gateway", "gateway_resets", "session", "reconnects",
             "reconnected_at_s", "on_link_loss", "losses", "estop_attempts", "per_robot"]


def test_one_gateway_keeps_the_shape_of_its_summary_events_and_log(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    install(monkeypatch, start=1.0, end=1.4, mode="closed")
    m = Mission(MissionOptions(RESUME, "cut://fault_free", config_text=TEXT, duration_s=3.0,
                               log_path=tmp_path / "log.mcap"))
    (link,) = m.links
    assert link.identity and link.robots == [1, 2, 3, 4] and not m.multi
    s = m.run().summary
    assert list(s["link"]) == LINK_KEYS
    (loss,) = s["link"]["losses"]
    assert list(loss) == ["detected_s", "last_heard_s", "end_s", "robots_stopped_by_s", "reason"]
    assert all(list(a) == ["t", "ok", "detail"] for a in s["link"]["estop_attempts"])
    lost = [r for r in s["reasons"] if r["code"] == "link_lost"]
    assert lost and lost[0]["text"].startswith("gateway link lost at t = ")
    texts = {e["kind"]: e["text"] for e in m.events}
    assert texts["link_lost"].startswith("LINK LOST: sim://fault_free: read failed")
    assert "every robot's failsafe has stopped it by t = " in texts["link_lost"]
    assert texts["reconnected"] == ("cut://fault_free: link restored, gateway re-configured "
                                    "(HELLO/READY, CONFIG); re-arming the robots")
    assert texts["estop"].startswith("E-STOP ")
    assert "resumed" in texts  # the one gateway's loss holds the team and re-bases it
    ticks = [rec for topic, _, rec in RunLogReader(tmp_path / "log.mcap") if topic == "/tick"]
    assert ticks and all(list(rec) == ["k", "link_up"] for rec in ticks)
    assert [rec["link_up"] for rec in ticks].count(False) > 10
