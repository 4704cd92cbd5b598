"""The board's UART: bytes cross the line at baud / 10 per second of the vehicle clock.

A pty ignores the baud rate and a Python process can write thousands of frames at once, so
the emulated firmware models its UART itself (ROV-LINK.md):

- TX: a frame is written to the device only when its last byte would have left a real UART
  (start of transmission = when the line is free, duration = 10 bits per byte / baud). Two
  queues: urgent frames (command replies, STATUSTEXT, SERVO_OUTPUT_RAW at a relay change)
  go first, without interrupting a frame already on the line; telemetry and parameter
  streams go in the normal queue. When the normal queue already holds more than
  `backlog_s` of line time, due telemetry is skipped and counted (`tx_skipped`) instead of
  piling up: a plan that does not fit the line falls behind visibly, it never bursts.
- RX: what the ground station wrote is handed to the firmware only once it would have
  arrived over the line (bytes / (baud / 10) after it was read, in order).
- The far end's buffer: bytes the device will not take (nobody reading) are lost, as on a
  line nobody listens to. A pty buffers about 20 KB, which is 1.8 s of a 115200 line in
  real time but only 1.8 s / speed of vehicle time when the firmware runs `speed` times
  faster; `spill_limit_bytes` (set by the runner to 20 KB x (speed - 1)) holds the rest in
  the firmware, so a ground station has the same 1.8 vehicle seconds of slack at any speed.
- Baud mismatch: on a pty the firmware can see the baud the other end configured (the
  slave's termios); when it differs from the firmware's own, both directions are
  resampled bit by bit the way a UART at the wrong rate would sample them, which yields the
  garbage a real board at the wrong baud rate gives.

Times here are vehicle-clock seconds (the runner scales wall time by --speed), so the line
is a `baud` line in the vehicle's world at any speed.
"""

from __future__ import annotations

import errno
import os
import termios
from collections import deque
from dataclasses import dataclass

BITS_PER_BYTE = 10  # 8N1: start + 8 data + stop

_SPEEDS = {getattr(termios, f"B{b}"): b for b in (
    50, 75, 110, 134, 150, 200, 300, 600, 1200, 1800, 2400, 4800, 9600, 19200, 38400, 57600,
    115200, 230400, 460800, 500000, 576000, 921600, 1000000, 1152000, 1500000, 2000000,
) if hasattr(termios, f"B{b}")}


class LineClosed(Exception):
    """The other end of the line is gone for good (every slave fd of the pty closed)."""


class FdTransport:
    """A raw file descriptor as the wire: the master end of a pty pair (what SimVehicle passes)."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        os.set_blocking(fd, False)
        self.name = f"fd:{fd}"

    def fileno(self) -> int:
        return self.fd

    def read(self) -> bytes:
        try:
            return os.read(self.fd, 65536)
        except BlockingIOError:
            return b""
        except OSError as exc:
            if exc.errno == errno.EIO:  # no process holds the slave end any more
                raise LineClosed(str(exc)) from None
            if exc.errno in (errno.EINTR, errno.EAGAIN):
                return b""
            raise

    def write(self, data: bytes) -> int:
        """Bytes accepted; a full buffer (nobody reading) swallows the rest, like a real line."""
        try:
            return os.write(self.fd, data)
        except BlockingIOError:
            return 0
        except OSError as exc:
            if exc.errno == errno.EIO:
                return 0
            raise

    def line_baud(self) -> int | None:
        """Baud the other end configured (pty slave termios), None if unknown."""
        try:
            attrs = termios.tcgetattr(self.fd)
        except (termios.error, OSError):
            return None
        return _SPEEDS.get(attrs[5])

    def close(self) -> None:
        try:
            os.close(self.fd)
        except OSError:
            pass


class PortTransport:
    """A device path opened through rov_hil.link.serial_port.SerialPort (a pty slave, a USB adapter)."""

    def __init__(self, path: str, baud: int) -> None:
        from rov_hil.link.serial_port import SerialPort

        self.port = SerialPort(path, baud)
        self.name = path

    def fileno(self) -> int:
        return self.port.fileno()

    def read(self) -> bytes:
        from rov_hil.link.serial_port import PortLost

        try:
            return self.port.read(65536)
        except PortLost as exc:
            raise LineClosed(str(exc)) from None

    def write(self, data: bytes) -> int:
        return self.port.write_nowait(data)

    def line_baud(self) -> int | None:
        return None  # a real line: the far end's setting cannot be seen

    def close(self) -> None:
        self.port.close()


def resample(data: bytes, tx_baud: int, rx_baud: int) -> bytes:
    """What a UART at rx_baud decodes from bytes sent back to back at tx_baud (8N1)."""
    if tx_baud == rx_baud or not data:
        return bytes(data)
    bits: list[int] = []
    for b in data:
        bits.append(0)
        bits.extend((b >> i) & 1 for i in range(8))
        bits.append(1)
    n = len(bits)
    tt = 1.0 / tx_baud
    tr = 1.0 / rx_baud

    def level(t: float) -> int:
        i = int(t / tt)
        return bits[i] if 0 <= i < n else 1

    out = bytearray()
    t = 0.0
    end = n * tt
    i = 0
    while True:
        # Next falling edge (1 -> 0 boundary) at or after t in the transmitted stream.
        i = max(i, int(t / tt))
        while i < n and not (bits[i] == 0 and (i == 0 or bits[i - 1] == 1) and i * tt >= t - 1e-15):
            i += 1
        if i >= n:
            break
        edge = i * tt
        if level(edge + 0.5 * tr) != 0:  # glitch, not a start bit
            t = edge + tt
            i += 1
            continue
        byte = 0
        for k in range(8):
            byte |= level(edge + (1.5 + k) * tr) << k
        stop_t = edge + 9.5 * tr
        if level(stop_t) == 1:
            out.append(byte)  # a framing error (stop bit 0) loses the byte instead
        t = stop_t
        if t >= end:
            break
    return bytes(out)


@dataclass
class UartStats:
    tx_bytes: int = 0
    tx_frames: int = 0
    tx_skipped: int = 0  # telemetry frames not sent because the line was full
    tx_lost_bytes: int = 0  # written while nobody read the other end
    rx_bytes: int = 0
    encode_errors: int = 0  # records that could not be encoded (dropped, never sent half-made)
    baud_mismatch: int | None = None  # the other end's baud when it differs from ours


class Uart:
    """The paced line between the firmware and whatever is on the other end of the device."""

    def __init__(self, transport, baud: int, *, backlog_s: float = 0.04, encode=None) -> None:
        """encode(record) -> bytes lets callers queue records: each is encoded when it goes
        on the line, so sequence numbers leave in order even when urgent frames overtake."""
        if baud <= 0:
            raise ValueError("baud must be positive")
        self.transport = transport
        self.encode = encode
        self._size_guess: dict[type, int] = {}
        self.baud = baud
        self.byte_s = BITS_PER_BYTE / baud
        self.limit_bytes = max(64, int(baud / BITS_PER_BYTE * backlog_s))
        self._urgent: deque[tuple[object, float, int]] = deque()
        self._normal: deque[tuple[object, float, int]] = deque()
        self._normal_bytes = 0
        self._current: tuple[bytes, float] | None = None  # frame on the line, its end time
        self._busy_until = 0.0
        self._rx: deque[tuple[float, bytes]] = deque()
        self._rx_free = 0.0
        self.stats = UartStats()
        self.last_encode_error = ""
        self._spill = bytearray()  # written to the line, not yet taken by the device
        self.spill_limit_bytes = 0
        self.peer_baud: int | None = None  # updated by check_peer_baud()

    # --- TX -----------------------------------------------------------------------------

    @property
    def normal_backlog_bytes(self) -> int:
        return self._normal_bytes

    @property
    def urgent_len(self) -> int:
        return len(self._urgent)

    @property
    def rx_len(self) -> int:
        return len(self._rx)

    def has_room(self, share: float = 1.0) -> bool:
        """True while the normal queue holds less than share * the backlog limit."""
        return self._normal_bytes < self.limit_bytes * share

    def _size(self, item) -> int:
        if isinstance(item, (bytes, bytearray)):
            return len(item)
        return self._size_guess.get(type(item), 40)

    def send_urgent(self, item, t: float) -> None:
        """Queue a frame (bytes) or a record (encoded when it goes on the line) first."""
        self._urgent.append((item, t, self._size(item)))

    def drop_queued(self, record_type: type) -> int:
        """Remove queued (not yet on the line) records of a type from the normal queue, e.g.
        SERVO_OUTPUT_RAW reports made stale by a relay change sent urgently."""
        keep = deque()
        dropped = 0
        for entry in self._normal:
            if type(entry[0]) is record_type:
                self._normal_bytes -= entry[2]
                dropped += 1
            else:
                keep.append(entry)
        self._normal = keep
        return dropped

    def send(self, item, t: float) -> None:
        n = self._size(item)
        self._normal.append((item, t, n))
        self._normal_bytes += n

    def skip(self, count: int = 1) -> None:
        self.stats.tx_skipped += count

    def service(self, t: float) -> float | None:
        """Write every frame whose transmission has ended by t; return the next end time.

        Frames that finished together go out in one write (a pty write costs tens of
        microseconds, which matters at --speed 20 and above)."""
        done: list[bytes] = []
        nxt = None
        while True:
            if self._current is None:
                if self._urgent:
                    item, t_enq, _n = self._urgent.popleft()
                elif self._normal:
                    item, t_enq, n = self._normal.popleft()
                    self._normal_bytes -= n
                else:
                    break
                if isinstance(item, (bytes, bytearray)):
                    frame = bytes(item)
                else:
                    try:
                        frame = self.encode(item)
                    except Exception as exc:
                        self.stats.encode_errors += 1
                        self.last_encode_error = f"{type(item).__name__} not encodable ({exc})"
                        continue
                    self._size_guess[type(item)] = len(frame)
                start = max(self._busy_until, t_enq)
                self._current = (frame, start + len(frame) * self.byte_s)
            frame, end = self._current
            if end > t:
                nxt = end
                break
            done.append(frame)
            self._busy_until = end
            self._current = None
        if done:
            self._emit(done)
        return nxt

    def _emit(self, frames: list[bytes]) -> None:
        data = b"".join(frames)
        wire = data
        # Looked at again at every write (one tcgetattr): the runner's periodic look leaves
        # a window after a ground station sets its baud in which clean frames would get out.
        self.check_peer_baud()
        if self.peer_baud is not None and self.peer_baud != self.baud:
            wire = resample(data, self.baud, self.peer_baud)
        self.stats.tx_frames += len(frames)
        self.stats.tx_bytes += len(data)
        if self._spill:
            self.flush_spill()
        if self._spill:  # still behind: queue behind what waits, in order
            room = self.spill_limit_bytes - len(self._spill)
            self._spill += wire[: max(0, room)]
            self.stats.tx_lost_bytes += max(0, len(wire) - max(0, room))
            return
        written = self.transport.write(wire) if wire else 0
        rest = len(wire) - written
        if rest:
            keep = min(rest, self.spill_limit_bytes)
            self._spill += wire[written : written + keep]
            self.stats.tx_lost_bytes += rest - keep

    def flush_spill(self) -> None:
        """Hand the device what it would not take before (call often)."""
        if self._spill:
            n = self.transport.write(bytes(self._spill))
            del self._spill[:n]

    @property
    def spill_bytes(self) -> int:
        return len(self._spill)

    # --- RX -----------------------------------------------------------------------------

    def poll_input(self, t: float) -> None:
        """Read what the device holds now; it arrives after its time on the line."""
        data = self.transport.read()
        if not data:
            return
        if self.peer_baud is not None and self.peer_baud != self.baud:
            data = resample(data, self.peer_baud, self.baud)
            if not data:
                return
        self._rx_free = max(self._rx_free, t) + len(data) * self.byte_s
        self._rx.append((self._rx_free, data))

    def received(self, t: float) -> bytes:
        """Bytes whose arrival over the line is complete by t."""
        out = bytearray()
        while self._rx and self._rx[0][0] <= t:
            out += self._rx.popleft()[1]
        self.stats.rx_bytes += len(out)
        return bytes(out)

    def next_rx_time(self) -> float | None:
        return self._rx[0][0] if self._rx else None

    def check_peer_baud(self) -> None:
        """Look at the baud rate the other end set (pty only)."""
        peer = self.transport.line_baud()
        self.peer_baud = peer
        self.stats.baud_mismatch = peer if (peer is not None and peer != self.baud) else None
