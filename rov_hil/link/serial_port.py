"""The one module that touches pyserial: SerialPort, and the one-line errors of a wrong or vanished port.

SerialPort is the one way the project opens a serial device (a real /dev/ttyACM0 or the
slave end of a pty to the emulated firmware): pyserial, exclusive, non-blocking, and every
failure a user can meet turned into a one-line UserError. A port that goes away while open
raises PortLost; the sockets of rov_hil.link.network raise it too, so whoever reads a link
meets one exception for a lost line whatever carries it.

Why apart from the frame codec: a port moves bytes and knows nothing of MAVLink; the codec
(rov_hil.link.frame_codec) turns bytes into records and knows nothing of ports. The guide asks
for one place that wraps pyserial, so a change of that library is a change here and nowhere
else; reconnecting is the link's (rov_hil.link.vehicle_link reopens a SerialPort).
"""

from __future__ import annotations

import errno
import os
import select

import serial

from rov_hil.errors import UserError


class PortLost(UserError):
    """The open port went away (board unplugged, emulated firmware gone): a runtime failure."""


DIALOUT_HINT = "add yourself to the dialout group: sudo usermod -aG dialout $USER, then log in again"


def _available_ports() -> list[str]:
    try:
        from serial.tools import list_ports

        return sorted(p.device for p in list_ports.comports())
    except Exception:  # listing is a courtesy; never let it hide the real error
        return []


def port_error(path: str, exc: BaseException) -> UserError:
    """One-line UserError for a failure to open a serial port."""
    code = getattr(exc, "errno", None)
    text = str(exc)
    low = text.lower()
    if code == errno.ENOENT or "no such file" in low:
        ports = _available_ports()
        hint = f"ports found: {', '.join(ports)}" if ports else "no serial ports found: is the board plugged in?"
        return UserError(f"no such port {path} ({hint})")
    if code in (errno.EACCES, errno.EPERM) or "permission denied" in low:
        return UserError(f"permission denied on {path}: {DIALOUT_HINT}")
    if code in (errno.EBUSY, errno.EAGAIN) or "exclusively lock" in low or "busy" in low:
        return UserError(f"port {path} is busy: another program has it open "
                         "(QGroundControl, MAVProxy, another hil run?); close it and try again")
    if code == errno.ENOTTY or "inappropriate ioctl" in low:
        return UserError(f"{path} is not a serial port")
    if code == errno.EISDIR:
        return UserError(f"{path} is a directory, not a serial port")
    reason = getattr(exc, "strerror", None) or text.split(": ", 1)[-1] or type(exc).__name__
    return UserError(f"cannot open port {path}: {reason}")


class SerialPort:
    """A serial device opened through pyserial: exclusive, non-blocking reads.

    The same class opens a real board (/dev/ttyACM0, /dev/ttyUSB0) and the slave end of the
    pty pair that `hil run --sim` makes for the emulated firmware, so both go through one
    code path. Opening errors are one-line UserErrors; a port that disappears while open
    raises PortLost.
    """

    def __init__(self, path: str, baud: int = 115200, *, exclusive: bool = True) -> None:
        self.path = str(path)
        if not isinstance(baud, int) or baud <= 0:
            raise UserError(f"baud rate must be a positive whole number, got {baud!r}")
        self.baud = baud
        try:
            self._ser = serial.Serial(self.path, baud, timeout=0, write_timeout=2.0, exclusive=exclusive)
        except (serial.SerialException, OSError) as exc:
            raise port_error(self.path, exc) from None
        except ValueError as exc:
            raise UserError(f"cannot open port {self.path} at {baud} baud: {exc}") from None
        self.rx_bytes = 0
        self.tx_bytes = 0

    def fileno(self) -> int:
        return self._ser.fileno()

    @property
    def is_open(self) -> bool:
        return bool(self._ser.is_open)

    def wait_readable(self, timeout_s: float) -> bool:
        """Wait until bytes are available (or timeout_s passes)."""
        if self._ser.in_waiting:
            return True
        try:
            ready, _, _ = select.select([self._ser.fileno()], [], [], max(timeout_s, 0.0))
        except (OSError, ValueError):
            return False
        return bool(ready)

    def read(self, max_bytes: int = 4096) -> bytes:
        """Whatever bytes have arrived, without waiting (b"" when none)."""
        try:
            data = self._ser.read(max_bytes)
        except (serial.SerialException, OSError) as exc:
            raise PortLost(f"lost the port {self.path} (unplugged, or the other end closed): {exc}") from None
        self.rx_bytes += len(data)
        return bytes(data)

    def write(self, data: bytes) -> None:
        try:
            self._ser.write(data)
        except serial.SerialTimeoutException:
            raise PortLost(f"writing to {self.path} timed out (flow control, or nothing reading?)") from None
        except (serial.SerialException, OSError) as exc:
            raise PortLost(f"lost the port {self.path} while writing: {exc}") from None
        self.tx_bytes += len(data)

    def write_nowait(self, data: bytes) -> int:
        """Write what the OS accepts now, without waiting; return the count (a UART's view:
        bytes that find no room are lost, as on a line nobody reads)."""
        try:
            n = os.write(self._ser.fileno(), data)
        except BlockingIOError:
            n = 0
        except OSError as exc:
            if exc.errno in (errno.EIO, errno.EAGAIN):
                n = 0
            else:
                raise PortLost(f"lost the port {self.path} while writing: {exc}") from None
        self.tx_bytes += n
        return n

    def close(self) -> None:
        try:
            self._ser.close()
        except Exception:
            pass

    def __enter__(self) -> SerialPort:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
