"""bench/auth_fil.py's traffic builder (no harness run): the COMMAND_BATCH frames it scripts for
the gateway, at 4 robots and at more than one batch's worth (``--robots 6`` / 16).

Each tick must carry every robot's unit once, 4 units a batch, only the first batch flagged
BATCH_FIRST, unused cells NO_ROBOT; keyed units must open with the robot's own end of its key (in
counter order), legacy units carry the seq as ctr_lo and a zero tag; ``sent`` dates each command
by its own batch frame's last byte.
"""

from __future__ import annotations

import pytest

import protocol
from bench import auth_fil
from bench.fil import BYTE_CYCLES
from host.link.auth import Endpoint, OpenStatus
from host.link.secure import UnitAuth
from protocol import radio_v2
from sim_robot import fil


@pytest.mark.parametrize("robots", [4, 6, 16])
@pytest.mark.parametrize("keyed", [False, True])
def test_every_robot_once_a_tick_four_units_a_batch(robots: int, keyed: bool) -> None:
    keys = auth_fil._keys(robots)
    auth = UnitAuth(keys, list(range(robots))) if keyed else None
    script, sent = auth_fil.traffic(0.08, auth, robots)
    ticks = int(0.08 * 100) - 4
    assert len(sent) == ticks * robots
    robot_end = {r: Endpoint(r, keys[r], host=False) for r in range(robots)}
    bursts = [(c, bytes.fromhex(t)) for c, _, t in script.lines if c >= fil.ms(40)]
    assert len(bursts) == ticks
    n_batches = -(-robots // radio_v2.BATCH_UNITS)
    for k, (at, burst) in enumerate(bursts):
        dec = protocol.FrameDecoder()
        msgs = dec.feed(burst)
        assert dict(dec.counters)["frames"] == n_batches and len(msgs) == n_batches
        payloads = [protocol.encode_payload(m) for m in msgs]
        seen: list[int] = []
        for b, p in enumerate(payloads):
            assert p[0] == (radio_v2.BATCH_FIRST if b == 0 else 0)
            cells = [p[1 + j * radio_v2.UNIT_SIZE:1 + (j + 1) * radio_v2.UNIT_SIZE]
                     for j in range(radio_v2.BATCH_UNITS)]
            for cell in cells:
                r = cell[0]
                if r == radio_v2.NO_ROBOT:
                    assert cell == bytes([radio_v2.NO_ROBOT]) + bytes(radio_v2.UNIT_SIZE - 1)
                    continue
                seen.append(r)
                body, trailer = cell[:radio_v2.UNIT_BODY], cell[radio_v2.UNIT_BODY:]
                if keyed:
                    assert robot_end[r].open(cell).status == OpenStatus.OK
                else:
                    assert trailer == (k + 1).to_bytes(2, "little") + bytes(4)
                left = int.from_bytes(body[1:3], "little", signed=True)
                assert left == 30 + (k % 100)
        assert seen == list(range(robots))
        # each command is dated by the last byte of its own batch frame
        ends = sorted({c for c, cmd in sent[k * robots:(k + 1) * robots]})
        frame_len = len(burst) // n_batches
        assert ends == [at + BYTE_CYCLES * frame_len * (b + 1) for b in range(n_batches)]


def test_a_tampered_unit_does_not_open() -> None:
    """The check above can fail: a flipped tag bit in the scripted bytes is refused."""
    keys = auth_fil._keys(4)
    script, _ = auth_fil.traffic(0.05, UnitAuth(keys, [0, 1, 2, 3]), 4)
    burst = bytes.fromhex(next(t for c, _, t in script.lines if c >= fil.ms(40)))
    msg = protocol.FrameDecoder().feed(burst)[0]
    p = bytearray(protocol.encode_payload(msg))
    cell = bytearray(p[1:1 + radio_v2.UNIT_SIZE])
    cell[-1] ^= 0x01
    assert Endpoint(cell[0], keys[cell[0]], host=False).open(bytes(cell)).status == OpenStatus.BAD_TAG
