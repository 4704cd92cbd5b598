"""The firmware's main loop: the vehicle clock, the 200 Hz step, the UART and the sleeping.

The vehicle clock runs `speed` times the wall clock (time.monotonic). The loop steps the
board whenever the vehicle clock has passed the next 5 ms step, services the UART, and
otherwise sleeps in select() on the device until the next step, the end of the frame on the
line or the arrival of input, so at 1x it leaves nearly all of a core idle. When the
machine cannot keep up (a very high --speed) the board runs flat out and the achieved
speed is reported; the vehicle clock never jumps.

Nothing the line brings, and nothing the model does, may stop the process: a fault in a
step or in the telemetry (a state gone non-finite, a value that cannot be encoded) resets
the plant to rest, is announced in a STATUSTEXT (at most one a vehicle second) and counted
(RunStats.model_faults); the vehicle clock still advances. With signing on, refused
messages are announced the same way ("Signing refused N: unsigned COMMAND_LONG") and
counted in SYS_STATUS.errors_comm, so the ground station sees that someone was refused.
"""

from __future__ import annotations

import json
import os
import select
import signal
import sys
import time
from dataclasses import asdict, dataclass

from rov_hil.firmware_sim.board import Board
from rov_hil.firmware_sim.uart import LineClosed, Uart
from rov_hil.telemetry import MAV_SEVERITY_CRITICAL, MAV_SEVERITY_WARNING, ServoOutputRaw, StatusText

MAX_CATCHUP_STEPS = 40  # steps per loop pass before input is looked at again
PTY_BUFFER_BYTES = 20_480  # what a Linux pty holds from the firmware before writes fail
WAKE_MARGIN_S = 50e-6
PEER_CHECK_S = 0.01  # wall seconds between looks at the other end's baud rate (and parent)
RELAY_SAVE_S = 2.0  # wall seconds between writes of the lifetime relay counts (a kill loses at most this)


@dataclass
class RunStats:
    wall_s: float = 0.0
    vehicle_s: float = 0.0
    steps: int = 0
    wakeups: int = 0
    cpu_s: float = 0.0
    tx_bytes: int = 0
    tx_frames: int = 0
    tx_skipped: int = 0
    tx_lost_bytes: int = 0
    rx_bytes: int = 0
    rx_frames: int = 0
    rx_bad_bytes: int = 0
    rx_crc_errors: int = 0
    handler_errors: int = 0
    model_faults: int = 0
    encode_errors: int = 0
    signature_rejects: int = 0
    urgent_queue: int = 0  # frames waiting, at the last look
    normal_queue_bytes: int = 0
    rx_queue: int = 0
    max_urgent_queue: int = 0
    max_normal_queue_bytes: int = 0
    spill_bytes: int = 0  # line bytes the device has not taken yet (a slow reader)
    max_spill_bytes: int = 0
    rss_kb: int = 0
    requested_speed: float = 1.0
    stop_reason: str = ""

    @property
    def achieved_speed(self) -> float:
        return self.vehicle_s / self.wall_s if self.wall_s > 0 else 0.0


class Runner:
    def __init__(self, board: Board, uart: Uart, *, speed: float = 1.0) -> None:
        self.board = board
        self.uart = uart
        self.speed = speed
        self.stop_reason: str | None = None
        self._anchor_wall = time.monotonic()
        self._anchor_vehicle = board.t_s
        board.on_speed = self.set_speed
        uart.encode = board.codec.encode  # records are encoded as they go on the line, in order
        uart.spill_limit_bytes = spill_limit(speed)
        self._due_window: list[int] = [0, 0]  # telemetry due / skipped in the current second
        self._window_end = 1.0
        self.stats = RunStats(requested_speed=speed)
        self._faults_announced = 0
        self._next_fault_note = 0.0
        self._last_fault = ""
        self._rejects_announced = 0
        self._rejects_seen: dict[str, int] = {}
        self._next_reject_note = 0.0
        self._encode_errors_seen = 0
        self.stats_path: str | None = None  # with stats_every_s: where snapshots go
        self.stats_every_s: float | None = None

    def set_speed(self, speed: float) -> None:
        now = time.monotonic()
        self._anchor_vehicle = self._vehicle_time(now)
        self._anchor_wall = now
        self.speed = speed
        self.uart.spill_limit_bytes = spill_limit(speed)

    def _vehicle_time(self, wall: float) -> float:
        return self._anchor_vehicle + (wall - self._anchor_wall) * self.speed

    def _wall_time(self, vehicle: float) -> float:
        return self._anchor_wall + (vehicle - self._anchor_vehicle) / self.speed

    def stop(self, reason: str) -> None:
        self.stop_reason = reason

    def run(self, duration_wall_s: float | None = None) -> RunStats:
        board, uart = self.board, self.uart
        start_wall = time.monotonic()
        start_vehicle = board.t_s
        cpu0 = time.process_time()
        parent = os.getppid()
        next_peer_check = 0.0
        next_stats = start_wall + self.stats_every_s if self.stats_every_s else None
        next_relay_save = start_wall + RELAY_SAVE_S
        fd = uart.transport.fileno()
        try:
            while self.stop_reason is None:
                now = time.monotonic()
                if duration_wall_s is not None and now - start_wall >= duration_wall_s:
                    self.stop("duration reached")
                    break
                if now >= next_peer_check:
                    next_peer_check = now + PEER_CHECK_S
                    uart.check_peer_baud()
                    if os.getppid() != parent:
                        self.stop("parent process gone")
                        break
                    self._note_queues()
                if now >= next_relay_save:
                    next_relay_save = now + RELAY_SAVE_S
                    board.save_relay_ops()
                if next_stats is not None and now >= next_stats:
                    next_stats = now + self.stats_every_s
                    self._collect(start_wall, start_vehicle, cpu0)
                    write_stats(self.stats, self.stats_path, quiet=True)
                target = self._vehicle_time(now)
                uart.flush_spill()
                uart.poll_input(target)  # bytes cannot have arrived before they were read
                steps = 0
                # The tick at t runs once the vehicle clock reaches t: it reads what arrived by
                # t, acts at t (replies, relay changes leave from t), and the plant then
                # advances to t + dt (telemetry of that state cannot leave before t + dt).
                while board.t_s <= target + 1e-9 and steps < MAX_CATCHUP_STEPS:
                    t = board.t_s
                    data = uart.received(t)
                    if data:
                        board.receive(data, t)
                    self._step(t)
                    uart.service(target)
                    steps += 1
                self.stats.steps += steps
                if steps == MAX_CATCHUP_STEPS and board.t_s <= self._vehicle_time(time.monotonic()):
                    # Cannot keep up: let the vehicle clock run as fast as we can step it,
                    # never jump it (timing on the vehicle clock stays right).
                    lag = self._vehicle_time(time.monotonic()) - board.t_s
                    if lag > 0.2 * self.speed:
                        self._anchor_vehicle = board.t_s
                        self._anchor_wall = time.monotonic()
                    continue
                # Sleep until the next step or the end of the frame on the line, or until input
                # arrives (read at once; handed to the board at its next step, as a 200 Hz loop
                # on a real board would).
                deadlines = [board.t_s]
                nxt = uart.service(target)
                if nxt is not None:
                    deadlines.append(nxt)
                wake = self._wall_time(min(deadlines))
                # select() rounds its timeout down to microseconds: wake a little late rather
                # than early, or the loop would spin through the last microseconds.
                timeout = max(0.0, wake - time.monotonic()) + WAKE_MARGIN_S
                if timeout > 0:
                    try:
                        select.select([fd], [], [], timeout)
                    except InterruptedError:
                        pass
                self.stats.wakeups += 1
        except LineClosed:
            self.stop("the other end closed the line")
        finally:
            board.save_relay_ops()  # the counts survive the power cycle
        self._collect(start_wall, start_vehicle, cpu0)
        return self.stats

    def _step(self, t: float) -> None:
        """One tick, guarded: a fault resets the plant and is announced, never fatal."""
        board = self.board
        try:
            board.step()
            self._flush_urgent(t)
            self._send_telemetry()
        except Exception as exc:
            self._model_fault(exc, t)
        self._announce(board.t_s)

    def _model_fault(self, exc: Exception, t: float) -> None:
        from rov_hil.firmware_sim.board import START_DEPTH_M
        from rov_hil.model import initial_state

        board = self.board
        self.stats.model_faults += 1
        board.model_resets += 1
        self._last_fault = str(exc) or type(exc).__name__
        board.urgent.clear()  # whatever the broken step queued may not be encodable
        nxt = max(board.t_s, t + board.dt_s)  # the vehicle clock always moves on
        try:
            if board.sim is not None:
                board.sim.reset(initial_state((0.0, 0.0, START_DEPTH_M)), nxt)
            else:
                board._t_s = nxt
        except Exception as again:
            self._last_fault = f"reset failed: {again}"
        print(f"firmware_sim: model fault at t={t:.3f} s, plant reset: {self._last_fault}", file=sys.stderr)

    def _announce(self, t: float) -> None:
        """STATUSTEXT for model faults and refused (signing) traffic, one a vehicle second."""
        st = self.stats
        if self.uart.stats.encode_errors > self._encode_errors_seen:
            # The state holds a value no message can carry: as bad as a non-finite one.
            self._encode_errors_seen = self.uart.stats.encode_errors
            self._model_fault(ValueError(self.uart.last_encode_error), t)
        if st.model_faults > self._faults_announced and t >= self._next_fault_note:
            n = st.model_faults - self._faults_announced
            self._faults_announced = st.model_faults
            self._next_fault_note = t + 1.0
            text = f"Model fault x{n}, plant reset: {self._last_fault}"
            self.uart.send_urgent(StatusText(MAV_SEVERITY_CRITICAL, text[:50]), t)
        ps = self.board.parser.stats
        if ps.signature_rejects > self._rejects_announced and t >= self._next_reject_note:
            # One line per kind refused since the last note: "Signing refused 3: unsigned COMMAND_LONG".
            self._rejects_announced = ps.signature_rejects
            self._next_reject_note = t + 1.0
            seen = self._rejects_seen
            for kind, count in ps.rejects_by_kind.items():
                n = count - seen.get(kind, 0)
                if n > 0:
                    seen[kind] = count
                    self.uart.send_urgent(StatusText(MAV_SEVERITY_WARNING, f"Signing refused {n}: {kind}"[:50]), t)

    def _note_queues(self) -> None:
        s, u = self.stats, self.uart
        s.urgent_queue, s.normal_queue_bytes, s.rx_queue = u.urgent_len, u.normal_backlog_bytes, u.rx_len
        s.spill_bytes = u.spill_bytes
        s.max_urgent_queue = max(s.max_urgent_queue, s.urgent_queue)
        s.max_normal_queue_bytes = max(s.max_normal_queue_bytes, s.normal_queue_bytes)
        s.max_spill_bytes = max(s.max_spill_bytes, s.spill_bytes)

    def _flush_urgent(self, t: float) -> None:
        board, uart = self.board, self.uart
        if board.urgent:
            for rec in board.urgent:
                if isinstance(rec, ServoOutputRaw):
                    # A relay change overtakes the queue: older reports must not follow it.
                    uart.drop_queued(ServoOutputRaw)
                uart.send_urgent(rec, t)
            board.urgent.clear()

    def _send_telemetry(self) -> None:
        board, uart = self.board, self.uart
        t = board.t_s
        self._flush_urgent(t)
        urgent, normal = board.telemetry()
        for rec in urgent:
            uart.send_urgent(rec, t)
        due = len(normal)
        skipped = 0
        for rec in normal:
            if uart.has_room():
                uart.send(rec, t)
            else:
                skipped += 1
        if skipped:
            uart.skip(skipped)
        # Parameter stream: fills the line's spare room, never crowds telemetry out.
        while board.param_stream_pending and uart.has_room(0.25):
            uart.send(board.next_param(), t)
        w = self._due_window
        w[0] += due
        w[1] += skipped
        if t >= self._window_end:
            board.drop_rate_comm = int(round(10000 * w[1] / w[0])) if w[0] else 0
            self._due_window = [0, 0]
            self._window_end = t + 1.0

    def _collect(self, start_wall: float, start_vehicle: float, cpu0: float) -> None:
        s = self.stats
        s.wall_s = time.monotonic() - start_wall
        s.vehicle_s = self.board.t_s - start_vehicle
        s.cpu_s = time.process_time() - cpu0
        u = self.uart.stats
        s.tx_bytes, s.tx_frames, s.tx_skipped, s.tx_lost_bytes, s.rx_bytes = (
            u.tx_bytes, u.tx_frames, u.tx_skipped, u.tx_lost_bytes, u.rx_bytes)
        s.encode_errors = u.encode_errors
        ps = self.board.parser.stats
        s.rx_frames, s.rx_bad_bytes, s.rx_crc_errors = ps.frames, ps.bad_bytes, ps.crc_errors
        s.signature_rejects = ps.signature_rejects
        s.handler_errors = self.board.handler_errors
        s.rss_kb = rss_kb()
        s.stop_reason = self.stop_reason or ""


def spill_limit(speed: float) -> int:
    """Bytes the firmware holds for a slow reader, so that at `speed` the far end has as much
    line time buffered as a pty gives at 1x (uart.Uart.spill_limit_bytes)."""
    return int(PTY_BUFFER_BYTES * max(0.0, speed - 1.0))


def rss_kb(pid: int | str = "self") -> int:
    """Resident memory of a process [kB] (VmRSS in /proc; 0 when unknown)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


def install_signal_handlers(runner: Runner) -> None:
    def _stop(signum, _frame):
        runner.stop(signal.Signals(signum).name)

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    try:
        signal.signal(signal.SIGHUP, _stop)
    except (AttributeError, ValueError):
        pass


def die_with_parent() -> None:
    """Ask Linux to send SIGTERM when the parent process dies (best effort)."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        PR_SET_PDEATHSIG = 1
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    except Exception:
        pass


def write_stats(stats: RunStats, path: str | None, *, quiet: bool = False) -> None:
    """The run's figures as JSON at `path` (replaced atomically), and a summary line on
    stderr unless quiet (the periodic snapshots of --stats-every)."""
    d = asdict(stats)
    d["achieved_speed"] = stats.achieved_speed
    if not quiet:
        line = (f"firmware_sim: {stats.vehicle_s:.2f} s vehicle in {stats.wall_s:.2f} s wall "
                f"({stats.achieved_speed:.1f}x, asked {stats.requested_speed:g}x), cpu {stats.cpu_s:.2f} s, "
                f"tx {stats.tx_bytes} B / {stats.tx_frames} frames, skipped {stats.tx_skipped}, "
                f"rx {stats.rx_bytes} B / {stats.rx_frames} frames, bad {stats.rx_bad_bytes} B"
                + (f", refused {stats.signature_rejects} (signing)" if stats.signature_rejects else "")
                + (f", model faults {stats.model_faults}" if stats.model_faults else "")
                + f"; {stats.stop_reason}")
        print(line, file=sys.stderr)
    if path:
        tmp = f"{path}.tmp"
        with open(tmp, "w") as f:
            json.dump(d, f, indent=1)
        os.replace(tmp, path)
