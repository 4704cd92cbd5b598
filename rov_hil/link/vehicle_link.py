"""VehicleLink: the ground station's end of the ROV link (rov_hil.link.records.Link).

One object owns the port (rov_hil.link.serial_port.SerialPort, the same for a real board and
for the emulated firmware's pty; or a network port of rov_hil.link.network), the two-way
.tlog, the optional UDP forward to QGroundControl/MAVProxy, and the link-health figures. Consumers see typed records
(rov_hil.telemetry) and a small send API; nothing here exposes a pymavlink object.

    link = VehicleLink.open("/dev/ttyACM0", 115200, tlog="logs/flight.tlog")
    link.wait_heartbeat(5.0)
    link.arm(); link.manual_control(600, 0, 500, 0)
    for frame in link.poll(0.05): ...

Threads: poll() may run in one thread (a console worker) while another calls arm(),
param_set() and friends; the blocking helpers then wait for the reply that the polling
thread reads. Used from a single thread, the helpers read the port themselves and keep
what they read for the next poll(), so a consumer never misses a frame.

A GCS HEARTBEAT goes out every heartbeat_period_s from poll() and from the helpers (the
vehicle's GCS failsafe watches it); pass None to send none.

Unplugging: when the port fails (a read or write error: the USB device vanished, the pty's
far end closed), the link is marked disconnected at once (health().connected False) and the
PortLost is raised once, from the call that met it. A link made by open() then retries the
same path with backoff (RETRY_FIRST_S doubling to RETRY_MAX_S) from poll(), which returns no
frames meanwhile; sends are dropped while disconnected (counted in dropped_while_lost), the
command helpers raise PortLost. A udev re-enumeration or a symlink to the device is enough:
the path is opened again as it is. take_notices() returns the lines that say what happened.
"""

from __future__ import annotations

import select
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path

from rov_hil.errors import UserError
from rov_hil.link.frame_codec import Codec, FrameParser, message_name
from rov_hil.link.network import Endpoint, UdpForward, open_endpoint
from rov_hil.link.records import LinkHealth
from rov_hil.link.requests import LinkTimeout, VehicleRequests  # noqa: F401 (LinkTimeout re-exported)
from rov_hil.link.serial_port import PortLost, SerialPort
from rov_hil.link.tlog import TlogWriter
from rov_hil.telemetry import (
    GCS_COMPONENT,
    GCS_SYSTEM,
    MAV_AUTOPILOT_INVALID,
    MAV_STATE_ACTIVE,
    MAV_TYPE_GCS,
    VEHICLE_COMPONENT,
    VEHICLE_SYSTEM,
    CommandAck,
    CommandLong,
    Frame,
    Heartbeat,
    Record,
)

RATE_WINDOW_S = 2.0
BACKLOG_MAX = 20000
RETRY_FIRST_S = 0.1
RETRY_MAX_S = 1.0


class _Waiter:
    __slots__ = ("match", "result")

    def __init__(self, match: Callable[[Frame], bool]) -> None:
        self.match = match
        self.result: Frame | None = None


class VehicleLink(VehicleRequests):
    """The link to one vehicle over one port (implements rov_hil.link.records.Link); the
    request-and-reply helpers (arm, set_mode, param_set, ...) come from VehicleRequests."""

    def __init__(self, port, *, tlog: str | Path | TlogWriter | None = None,
                 udp_out: tuple[str, int] | None = None, heartbeat_period_s: float | None = 1.0,
                 signing_key: bytes | None = None, system: int = GCS_SYSTEM, component: int = GCS_COMPONENT,
                 reopen: Callable[[], object] | None = None) -> None:
        self.port = port
        self.codec = Codec(system, component)
        if signing_key is not None:
            # Accept an unsigned vehicle (the vehicle decides what it accepts), but once it has
            # been heard signing with our key, nothing unsigned, forged or replayed in its name.
            self.codec.enable_signing(signing_key, allow_unsigned=lambda name: True, lock_verified_sources=True)
        self.parser = FrameParser(self.codec)
        self._reopen = reopen
        self._state_lock = threading.Lock()
        self._lost_at: float | None = None
        self._retry_at = 0.0
        self._retry_s = RETRY_FIRST_S
        self._last_retry_error: str | None = None
        self._io_base = [0, 0]  # rx, tx bytes of ports closed before this one
        self._notices: deque[str] = deque(maxlen=100)
        self.reconnects = 0
        self.dropped_while_lost = 0
        if isinstance(tlog, TlogWriter) or tlog is None:
            self.tlog = tlog
        else:
            self.tlog = TlogWriter(tlog)
        self.udp = UdpForward(*udp_out) if udp_out else None
        self._udp_parser = FrameParser(Codec(0, 0)) if self.udp else None
        self._next_heartbeat = 0.0
        self._heartbeat_period_s = heartbeat_period_s
        self.target_system = VEHICLE_SYSTEM
        self.target_component = VEHICLE_COMPONENT
        self._read_lock = threading.Lock()
        self._write_lock = threading.Lock()
        self._cond = threading.Condition()
        self._waiters: list[_Waiter] = []
        self._backlog: deque[Frame] = deque(maxlen=BACKLOG_MAX)
        self._latest: dict[type, Record] = {}
        self._arrivals: dict[str, deque[float]] = {}
        self._last_seq: dict[tuple[int, int], int] = {}
        self._lost_by_source: dict[tuple[int, int], int] = {}
        self._received = 0
        self._lost = 0
        self._first_rx_at: float | None = None
        self._vehicle_heartbeat_at: float | None = None
        self._rtt: float | None = None
        self._commands_out: dict[int, float] = {}  # command id -> when the last one was sent
        self._closed = False
        self._lost_port: str | None = None
        self.forwarded_from_udp = 0

    @property
    def heartbeat_period_s(self) -> float | None:
        """Seconds between GCS HEARTBEATs (None: none). Shortening it takes effect at once
        (e.g. when the vehicle's clock is sped up, its failsafe times shrink with it)."""
        return self._heartbeat_period_s

    @heartbeat_period_s.setter
    def heartbeat_period_s(self, value: float | None) -> None:
        self._heartbeat_period_s = value
        if value is not None:
            self._next_heartbeat = min(self._next_heartbeat, time.monotonic() + value)

    @classmethod
    def open(cls, device: str, baud: int = 115200, *, reconnect: bool = True, **kw) -> VehicleLink:
        """Open a serial device (real board or pty slave); UserError with one line on failure.
        reconnect: when the device goes away, open the same path again once it is back."""
        reopen = (lambda: SerialPort(device, baud)) if reconnect else None
        return cls(SerialPort(device, baud), reopen=reopen, **kw)

    @classmethod
    def connect(cls, endpoint: Endpoint, *, reconnect: bool = True, **kw) -> VehicleLink:
        """Open a network link (rov_hil.link.network: udpin, udpout, tcp); UserError with one
        line on failure. reconnect: a TCP connection that drops is opened again once the
        server is back (UDP has nothing to lose)."""
        reopen = (lambda: open_endpoint(endpoint)) if reconnect and endpoint.kind == "tcp" else None
        return cls(open_endpoint(endpoint), reopen=reopen, **kw)

    @property
    def path(self) -> str:
        return getattr(self.port, "path", "?")

    @property
    def baud(self) -> int:
        return getattr(self.port, "baud", 0)

    # --- Link protocol ------------------------------------------------------------------

    def poll(self, timeout_s: float = 0.05) -> list[Frame]:
        """Frames that arrived (waiting at most timeout_s for the first); all are logged.
        Raises PortLost once when the port fails; see the module notes on reconnecting."""
        self._maybe_heartbeat()
        with self._read_lock:
            out = list(self._backlog)
            self._backlog.clear()
            if self._lost_port is not None and not self._closed:
                if not self._try_reopen():
                    if not out and timeout_s > 0:
                        time.sleep(max(0.0, min(timeout_s, self._retry_at - time.monotonic())))
                    return out
            out += self._read_some(0.0 if out else timeout_s)
        self._maybe_heartbeat()
        return out

    def send(self, record: Record) -> None:
        """Encode, write and log one record to the vehicle (dropped while disconnected)."""
        with self._write_lock:
            if self._lost_port is not None:
                self.dropped_while_lost += 1
                return
            raw = self.codec.encode(record)
            self._write_raw(raw)
            if isinstance(record, CommandLong):
                # Its COMMAND_ACK gives the round trip (health().command_rtt_s), whoever sent it.
                self._commands_out[record.command] = time.monotonic()

    @property
    def connected(self) -> bool:
        return not self._closed and self._lost_port is None

    def take_notices(self) -> list[str]:
        """Lines about the port since the last call: lost, reconnected (oldest first)."""
        out = []
        while self._notices:
            out.append(self._notices.popleft())
        return out

    # --- losing and regaining the port ------------------------------------------------------

    def _mark_lost(self, exc: BaseException) -> bool:
        """Note that the port failed; True the first time (the caller then raises)."""
        with self._state_lock:
            if self._lost_port is not None or self._closed:
                return False
            self._lost_port = str(exc)
            self._lost_at = time.monotonic()
            self._retry_s = RETRY_FIRST_S
            self._retry_at = self._lost_at + self._retry_s
            self._last_retry_error = None
            self._io_base[0] += getattr(self.port, "rx_bytes", 0)
            self._io_base[1] += getattr(self.port, "tx_bytes", 0)
            try:
                self.port.close()  # releases the device (and its lock) for its return
            except Exception:
                pass
            self.parser.reset()
            what = "reconnecting when it is back" if self._reopen is not None else "not reconnecting"
            self._notices.append(f"{exc}; {what}")
            return True

    def _try_reopen_locked(self) -> bool:
        with self._read_lock:
            return self._lost_port is None or self._try_reopen()

    def _try_reopen(self) -> bool:
        """Open the device again if it is due and back; True once connected again."""
        if self._reopen is None:
            return False
        now = time.monotonic()
        if now < self._retry_at:
            return False
        try:
            port = self._reopen()
        except (UserError, OSError) as exc:
            self._retry_s = min(RETRY_MAX_S, self._retry_s * 2)
            self._retry_at = time.monotonic() + self._retry_s
            self._last_retry_error = str(exc)
            return False
        with self._write_lock, self._state_lock:
            self.port = port
            self._lost_port = None
            self._last_seq.clear()  # the board may have rebooted; an outage is not "loss"
            self.reconnects += 1
            self._notices.append(f"reconnected to {self.path} after {now - (self._lost_at or now):.1f} s")
        self._next_heartbeat = 0.0  # tell the vehicle at once that its ground station is back
        return True

    def health(self) -> LinkHealth:
        now = time.monotonic()
        rates = {}
        # Over the last RATE_WINDOW_S, or since the first frame (at least 1 s) when more recent.
        window = max(1.0, min(RATE_WINDOW_S, now - self._first_rx_at)) if self._first_rx_at is not None else 0.0
        for name, times in list(self._arrivals.items()):
            while times and times[0] < now - RATE_WINDOW_S:
                times.popleft()
            if times and window > 0:
                rates[name] = len(times) / window
        st = self.parser.stats
        total = self._received + self._lost
        return LinkHealth(
            connected=self.connected,
            heartbeat_age_s=None if self._vehicle_heartbeat_at is None else now - self._vehicle_heartbeat_at,
            rates_hz=rates,
            received=self._received,
            lost=self._lost,
            loss_pct=100.0 * self._lost / total if total else 0.0,
            bad_bytes=st.bad_bytes,
            crc_errors=st.crc_errors + st.unknown_ids,
            signature_rejects=st.signature_rejects,
            command_rtt_s=self._rtt,
            tx_bytes=self._io_base[1] + (getattr(self.port, "tx_bytes", 0) if self.connected else 0),
            rx_bytes=self._io_base[0] + (getattr(self.port, "rx_bytes", 0) if self.connected else 0),
            signed=self.codec.signing is not None,
        )

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._reopen = None
        try:
            self.port.close()
        finally:
            if self.tlog is not None:
                self.tlog.close()
            if self.udp is not None:
                self.udp.close()

    def __enter__(self) -> VehicleLink:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- state --------------------------------------------------------------------------

    def latest(self, record_type: type) -> Record | None:
        """The last record of this type received from the vehicle (None if never)."""
        return self._latest.get(record_type)

    # --- reading ------------------------------------------------------------------------

    def _read_some(self, timeout_s: float) -> list[Frame]:
        """Read once (waiting up to timeout_s); caller holds the read lock."""
        if self._closed or self._lost_port is not None:
            return []
        try:
            fds = [self.port.fileno()]
        except Exception:  # closed under us (lost from the writing thread)
            return []
        if self.udp is not None:
            fds.append(self.udp.fileno())
        if timeout_s > 0:
            try:
                select.select(fds, [], [], timeout_s)
            except (OSError, ValueError):
                pass
        out: list[Frame] = []
        try:
            data = self.port.read(65536)
        except PortLost as exc:
            if self._mark_lost(exc):
                raise
            return []
        if data:
            now_us = time.time_ns() // 1000
            out = self.parser.feed(data)
            if self.tlog is not None:
                self.tlog.write_many([f.raw for f in out], now_us)  # one system call for the lot
            for frame in out:
                self._ingest(frame, now_us)
        if self.udp is not None:
            self._pump_udp()
        return out

    def _ingest(self, frame: Frame, now_us: int) -> None:
        now = time.monotonic()
        rec = frame.record
        key = (frame.src_system, frame.src_component)
        last = self._last_seq.get(key)
        if last is None:
            self._last_seq[key] = frame.seq
        else:
            gap = (frame.seq - last - 1) & 0xFF
            if gap < 128:
                self._lost += gap
                self._lost_by_source[key] = self._lost_by_source.get(key, 0) + gap
                self._last_seq[key] = frame.seq
            elif (last - frame.seq) & 0xFF <= 8:
                # Just behind the newest: a late frame (reordered on the way), not lost after all.
                if self._lost_by_source.get(key, 0) > 0:
                    self._lost_by_source[key] -= 1
                    self._lost -= 1
            else:
                self._last_seq[key] = frame.seq  # the sender restarted its count (a reboot)
        self._received += 1
        if self._first_rx_at is None:
            self._first_rx_at = now
        self._arrivals.setdefault(message_name(rec), deque()).append(now)
        if isinstance(rec, CommandAck) and rec.command in self._commands_out:
            self._rtt = now - self._commands_out.pop(rec.command)
        if isinstance(rec, Heartbeat) and rec.type != MAV_TYPE_GCS:
            self._vehicle_heartbeat_at = now
            self.target_system = frame.src_system
            self.target_component = frame.src_component
        if frame.src_system == self.target_system:
            self._latest[type(rec)] = rec
        if self.udp is not None:
            self.udp.send(frame.raw)
        if self._waiters:
            with self._cond:
                for w in self._waiters:
                    if w.result is None and w.match(frame):
                        w.result = frame
                self._cond.notify_all()

    def _pump_udp(self) -> None:
        """Pass what the other ground station sent on to the vehicle (and log it)."""
        for datagram in self.udp.receive():
            for frame in self._udp_parser.feed(datagram):
                with self._write_lock:
                    self._write_raw(frame.raw)
                self.forwarded_from_udp += 1

    def _write_raw(self, raw: bytes) -> None:
        try:
            self.port.write(raw)
        except PortLost as exc:
            if self._mark_lost(exc):
                raise
            return
        if self.tlog is not None:
            self.tlog.write(raw)

    def _maybe_heartbeat(self) -> None:
        if self.heartbeat_period_s is None or self._closed or self._lost_port is not None:
            return
        now = time.monotonic()
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + self.heartbeat_period_s
            self.send(Heartbeat(MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE))

    def wait_for(self, match: Callable[[Frame], bool], timeout_s: float,
                 before: Callable[[], None] | None = None) -> Frame | None:
        """Wait for a frame matching `match` (after calling `before`, e.g. a send)."""
        if self._lost_port is not None and not self._try_reopen_locked():
            raise PortLost(f"not connected: {self._lost_port}")
        waiter = _Waiter(match)
        with self._cond:
            self._waiters.append(waiter)
        try:
            if before is not None:
                before()
            deadline = time.monotonic() + timeout_s
            while waiter.result is None:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                if self._read_lock.acquire(blocking=False):
                    try:
                        self._backlog.extend(self._read_some(min(0.02, left)))
                    finally:
                        self._read_lock.release()
                else:
                    with self._cond:
                        if waiter.result is None:
                            self._cond.wait(min(0.02, left))
                self._maybe_heartbeat()
        finally:
            with self._cond:
                self._waiters.remove(waiter)
        return waiter.result
