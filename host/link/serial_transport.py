"""Serial devices, TCP sockets and pyserial's loop:// through ``serial.serial_for_url``."""

from __future__ import annotations

import contextlib

import serial

from host.link.errors import LinkLostError, TransportError
from host.link.ftdi import latency_warning
from host.link.transport import Transport

DEFAULT_BAUDRATE = 1_000_000  # the gateway firmware (firmware/README.md)
READ_CHUNK = 4096


class SerialTransport(Transport):
    """pyserial behind the Transport interface.

    ``warnings`` lists human-readable notes found when opening (e.g. an FTDI
    adapter's latency timer above 1 ms); the CLI prints them.
    """

    def __init__(self, url: str, baudrate: int = DEFAULT_BAUDRATE) -> None:
        super().__init__(url)
        path = url[len("serial://") :] if url.startswith("serial://") else url
        try:
            self._port = serial.serial_for_url(path, baudrate=baudrate, timeout=0, write_timeout=1.0)
        except (serial.SerialException, ValueError, OSError) as exc:
            raise TransportError(f"{url}: cannot open: {exc}") from exc
        self.warnings: list[str] = []
        note = latency_warning(path)
        if note:
            self.warnings.append(note)

    def _write_internal(self, data: bytes) -> None:
        try:
            self._port.write(data)
        except (serial.SerialException, OSError) as exc:
            raise LinkLostError(f"{self.url}: write failed: {exc}") from exc

    def _read_internal(self, timeout: float) -> bytes:
        try:
            data = bytes(self._port.read(READ_CHUNK))  # timeout 0: whatever is there now
            if data or timeout <= 0:
                return data
            self._port.timeout = timeout
            try:
                first = bytes(self._port.read(1))
            finally:
                self._port.timeout = 0
            return first + bytes(self._port.read(READ_CHUNK)) if first else b""
        except (serial.SerialException, OSError) as exc:
            raise LinkLostError(f"{self.url}: read failed: {exc}") from exc

    def _close_internal(self) -> None:
        with contextlib.suppress(serial.SerialException, OSError):
            self._port.close()

    def _reset_input_internal(self) -> None:
        try:
            self._port.reset_input_buffer()
        except (serial.SerialException, OSError) as exc:
            raise LinkLostError(f"{self.url}: {exc}") from exc
