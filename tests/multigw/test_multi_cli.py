"""``daftc run`` on a lab file with a ``gateways:`` section: the gateways' ports come from the file,
the summary lists them; ``--port`` with it is refused with a clear error and nothing written (the
pre-arm checks with gateways: tests/multigw/test_multi_checks.py)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from host.cli import main
from host.cli_mission import DEMO_CONFIG

GW = """gateways:
  - {port: "sim://two_gateways?gateway=0", channel: 76, robots: [1, 2]}
  - {port: "sim://two_gateways?gateway=1", channel: 90, robots: [3, 4], radio_ids: [1, 2]}
"""


def _lab(tmp_path: Path) -> Path:
    lab = tmp_path / "lab.yaml"
    lab.write_text(GW + DEMO_CONFIG.read_text())
    return lab


def test_daftc_run_drives_the_gateways_of_the_lab_file(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    rc = main(["run", "--config", str(_lab(tmp_path)), "--clock", "lockstep", "--duration", "1",
               "--out", str(out), "--no-plots", "--skip-checks"])
    printed = capsys.readouterr().out
    assert rc == 0, printed
    assert "4 robots on 2 gateways (sim://two_gateways?gateway=0, sim://two_gateways?gateway=1)" in printed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"] == "completed"
    assert [g["robots"] for g in summary["link"]["gateways"]] == [[1, 2], [3, 4]]


@pytest.mark.parametrize(("extra", "words"), [
    (["--port", "sim://partial_fault", "--skip-checks"],
     "--port sim://partial_fault and a gateways: section"),
])
def test_daftc_run_refuses_what_it_cannot_do_with_gateways(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], words: str
) -> None:
    out = tmp_path / "out"
    rc = main(["run", "--config", str(_lab(tmp_path)), "--clock", "lockstep", "--duration", "1",
               "--out", str(out), "--no-plots", *extra])
    err = capsys.readouterr().err
    assert rc == 2 and words in err, err
    assert not out.exists()
