"""The host's link to a gateway: byte transports opened by URL, and the gateway session on top.

    transport = open_transport("/dev/ttyUSB0", baudrate=1_000_000)   # or socket://, loop://, virtual://
    transport.write(frame); data = transport.read(timeout=0.01)

Backends are chosen by the URL's scheme (see :data:`host.link.transport.BACKENDS`); every backend
passes the one contract suite in tests/link/test_transport_contract.py.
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
