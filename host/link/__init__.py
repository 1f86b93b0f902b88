"""The host's link to a gateway: byte transports opened by URL, and the gateway session on top.

    transport = open_transport("/dev/ttyUSB0", baudrate=1_000_000)   # or socket://, loop://, virtual://
    transport.write(frame); data = transport.read(timeout=0.01)

Backends are chosen by the URL's scheme (see :data:`host.link.transport.BACKENDS`); every backend
passes the one contract suite in tests/link/test_transport_contract.py.  ``sim://SCENARIO`` is the
emulator in this process (host/link/inprocess.py).  ``hostile:KEY=VALUE,...:URL`` puts a seeded
damaging line in front of any of them (host/link/hostile.py):

    hostile:flip=1e-4,drop=1e-3,dup=1e-3,dropframe=1e-3,dupframe=1e-3,garbage=0.02,seed=7:sim://partial_fault

flips bits (``flip`` per bit), loses and doubles bytes (``drop``, ``dup`` per byte) and whole
frames (``dropframe``, ``dupframe``), and puts garbage chunks before frames (``garbage`` per
frame), in both directions (``dir=tx|rx`` for one), counting what it did per direction.

The gateway session (host/link/session.py) does the handshake, with retries, and every read of
the link after it: ``poll`` on the wall clock, ``wait_tick`` in lockstep over a stream
(protocol/README.md, "Lockstep over a stream").
"""

from host.link.errors import (
    LinkError,
    LinkLostError,
    TransportClosedError,
    TransportError,
)
from host.link.transport import BACKENDS, Transport, open_transport

__all__ = [
    "BACKENDS",
    "LinkError",
    "LinkLostError",
    "Transport",
    "TransportClosedError",
    "TransportError",
    "open_transport",
]
