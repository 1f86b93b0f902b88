"""bench/codec.py's COBS comparison: both implementations give the same bytes, every figure is there."""

from __future__ import annotations

import json

import pytest

from bench import codec


def test_the_handwritten_cobs_kept_for_comparison_matches_the_package() -> None:
    for raw in (b"", b"\x00", b"\x11\x00\x00\x22", bytes(range(64)), bytes(range(1, 200)) + b"\x00"):
        enc = codec.protocol.cobs_encode(raw)
        assert codec.handwritten_cobs_encode(raw) == enc
        assert codec.handwritten_cobs_decode(enc) == raw == codec.protocol.cobs_decode(enc)


def test_the_bench_reports_both_cobs_and_the_reference(capsys: pytest.CaptureFixture[str]) -> None:
    assert codec.main(["--frames", "40", "--repeats", "1", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    for frames in ("COMMAND", "TELEMETRY"):
        c = report["cobs"][frames]
        for impl in ("package", "handwritten"):
            assert c[f"{impl}_encode_ns"] > 0 and c[f"{impl}_decode_ns"] > 0
        assert c["encode_speedup"] == pytest.approx(c["handwritten_encode_ns"] / c["package_encode_ns"])
    assert all(report["reference"][when]["reference_ms"] > 0 for when in ("before", "after"))
