"""``daftc protocol decode``: any length of hex or a capture file decodes; bad input is one clear
line on stderr with exit 2 (the DaftcError path of host/cli.py), never a traceback."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import protocol
from host.cli import main
from protocol.cli import DecodeInputError, decode_input
from protocol.vectors.make import VALID

FRAMES = [bytes.fromhex(v["frame_hex"]) for v in json.loads(Path(VALID).read_text())["vectors"]
          if v["leg"] == "serial"]
STREAM = b"".join(FRAMES)


def _decode(capsys: pytest.CaptureFixture[str], arg: str) -> tuple[int, str, str]:
    code = main(["protocol", "decode", arg])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_hex_longer_than_a_file_name_decodes_every_frame(capsys: pytest.CaptureFixture[str]) -> None:
    hexed = STREAM.hex()
    assert len(hexed) > 1000 and len(FRAMES) > 10  # far past the 255-byte limit on a file name
    code, out, err = _decode(capsys, hexed)
    assert code == 0, err
    assert len(out.splitlines()) == len(FRAMES)
    assert out.splitlines() == [str(m) for m in protocol.FrameDecoder().feed(STREAM)]
    assert f"{len(FRAMES)} frames decoded from {len(STREAM)} bytes" in err


def test_hex_with_spaces_and_newlines(capsys: pytest.CaptureFixture[str]) -> None:
    spaced = "\n".join(" ".join(f"{b:02x}" for b in f) for f in FRAMES[:3])
    code, out, _ = _decode(capsys, spaced)
    assert code == 0 and len(out.splitlines()) == 3


def test_a_long_capture_file_decodes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cap = tmp_path / "capture.bin"
    cap.write_bytes(STREAM * 20)
    code, out, err = _decode(capsys, str(cap))
    assert code == 0, err
    assert len(out.splitlines()) == 20 * len(FRAMES)


def test_a_file_named_like_hex_is_read_with_a_path(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    Path("cafe").write_bytes(FRAMES[0])
    assert decode_input("cafe") == b"\xca\xfe"  # hex wins
    assert decode_input("./cafe") == FRAMES[0]


@pytest.mark.parametrize(
    ("arg", "words"),
    [
        ("zz", "'zz' is neither hex ('z' at position 0 is not a hex digit) nor an existing file"),
        ("03010g", "'g' at position 5 is not a hex digit"),
        ("abc", "odd number of hex digits (3)"),
        ("0301010101010103 0c0f0", "odd number of hex digits (21)"),
        ("", "nothing to decode: the argument is empty"),
        ("   ", "nothing to decode: the argument is empty"),
        ("z" * 300, "nor a readable file (File name too long)"),
        ("missing/capture.bin", "missing/capture.bin: no such file"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(capsys: pytest.CaptureFixture[str], arg: str, words: str) -> None:
    code, out, err = _decode(capsys, arg)
    assert code == 2 and out == ""
    assert err.startswith("daftc protocol: error: ") and words in err, err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_a_directory_or_an_empty_file_is_an_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _decode(capsys, str(tmp_path))
    assert code == 2 and "is a directory" in err
    empty = tmp_path / "empty.bin"
    empty.write_bytes(b"")
    code, _, err = _decode(capsys, str(empty))
    assert code == 2 and "the file is empty" in err
    with pytest.raises(DecodeInputError):
        decode_input(str(empty))


def test_bad_and_unfinished_frames_are_counted_with_exit_1(capsys: pytest.CaptureFixture[str]) -> None:
    flipped = bytearray(FRAMES[0])
    flipped[3] ^= 0x01
    code, out, err = _decode(capsys, (bytes(flipped) + FRAMES[1]).hex())
    assert code == 1 and len(out.splitlines()) == 1
    assert "1 frames decoded" in err and "errors:" in err
    code, out, err = _decode(capsys, (FRAMES[0] + FRAMES[1][:-1]).hex())  # the last delimiter missing
    assert code == 1 and len(out.splitlines()) == 1
    assert f"{len(FRAMES[1]) - 1} bytes after the last delimiter not decoded" in err
