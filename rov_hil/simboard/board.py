"""The emulated board as a subprocess on a pty pair, with its relay pins recorded and its
sensors fed from the model.

    with SimBoard() as board:                       # builds the firmware and simboard if stale
        link = VehicleLink.open(board.path, 115200)  # the slave end, opened like /dev/ttyACM0
        ...
        board.pins                                   # every change of the relay pins, emulated time
        board.hang()                                 # the CPU stops: the watchdog must reset it

Which end gets what is as in rov_hil.link.pty_pair: the ground station opens the pty's SLAVE path
through the serial code users run; simboard gets the MASTER fd (--uart-fd) and paces the
line itself through the AVR's UART model. The parent keeps its own slave fd open, so the
board never sees the line close between connections.

Sensors (`sensors=`):
- "model" (default): the 6-DOF model runs here (rov_hil.model.Simulator, real time x speed),
  its thrusters driven by the relay PINS the board drives (after the vehicle's contact
  delay), and its state goes to the emulated MPU-9250, AK8963 and MS5837 through
  rov_hil.sim.sensors.SensorSuite (the same noise as firmware_sim): the model in the loop
  through the board's own sensor drivers.
- "still": a vehicle at rest, level, heading north, 1 m down (simboard's default truth).
- "hil": the bus sensors lie still on a desk at the surface; the ground station's HIL bridge
  sends HIL_SENSOR over the link (hil run --sim-board --hil).
"""

from __future__ import annotations

import os
import subprocess
import tempfile
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

from rov_hil.errors import UserError
from rov_hil.link.pty_pair import ChildProcess, PtyPair
from rov_hil.simboard.build import ensure_built
from rov_hil.simboard.eeprom import write_image
from rov_hil.simboard.relays import PinEvent, levels_from_pins

MODEL_STEP_S = 0.005
CLOCK_EVERY_US = 5000  # simboard reports its clock this often; the model follows it
SENSOR_PERIOD_S = 0.005  # truth written to the emulated sensors at 200 Hz (the firmware reads them at 50 Hz)
DESK_PRESSURE_HPA = 1013.25


@dataclass
class BoardRecord:
    """What the launcher read from simboard's event channel."""

    pins: list[PinEvent] = field(default_factory=list)
    resets: list[tuple[int, str]] = field(default_factory=list)  # (t_us, cause)
    hangs: list[int] = field(default_factory=list)
    uart_baud: int | None = None
    stats: dict[str, float] = field(default_factory=dict)
    exit_reason: str | None = None
    ready_line: str = ""


class SimBoard(ChildProcess):
    """simboard running the firmware image on a pty pair, as a context manager.

    Options: baud (the PC side's termios), speed (emulated / wall; the board's clock is
    the AVR's), sensors ("model", "still", "hil"), imu / baro (present on the bus),
    battery_V (default: the vehicle's supply), vehicle (file), seed, no_noise,
    signing_key (32 bytes: the board boots with it in EEPROM, as after a SETUP_SIGNING),
    eeprom (a file that persists the EEPROM across runs), elf (another image).
    """

    description = "emulated board"  # what `hil run` calls it in its messages

    def __init__(self, *, baud: int = 115200, speed: float = 1.0, sensors: str = "model", imu: bool = True,
                 baro: bool = True, battery_V: float | None = None, vehicle: str | Path | None = None, seed: int = 0,
                 no_noise: bool = False, signing_key: bytes | None = None, eeprom: str | Path | None = None,
                 elf: str | Path | None = None, stats_every_s: float | None = None) -> None:
        if sensors not in ("model", "still", "hil"):
            raise ValueError(f"sensors must be model, still or hil, got {sensors!r}")
        if not speed > 0:
            raise UserError("--speed must be positive")
        self.baud = baud
        self.speed = speed
        self.sensors = sensors
        self.imu, self.baro = imu, baro
        self.battery_V = battery_V
        self.vehicle_path = vehicle
        self.seed = seed
        self.no_noise = no_noise
        self.signing_key = signing_key
        self.eeprom = Path(eeprom) if eeprom else None
        self.elf = Path(elf) if elf else None
        self.stats_every_s = stats_every_s
        self.record = BoardRecord()
        self.path = ""
        self.pty: PtyPair | None = None
        self.process: subprocess.Popen | None = None
        self._stderr = None
        self._tmp: tempfile.TemporaryDirectory | None = None
        self._reader: threading.Thread | None = None
        self._feeder: threading.Thread | None = None
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._cond = threading.Condition()
        self._write_lock = threading.Lock()
        self._pins = 0
        self.board_t_us = 0  # the board's clock (emulated time since power-on), from its events
        self.model = None  # rov_hil.model.Simulator when sensors == "model"
        self.sensor_lines = 0
        self.recent_lines: deque[str] = deque(maxlen=50)

    # --- life cycle ------------------------------------------------------------------------

    def command(self, simboard: Path, elf: Path, fd: int) -> list[str]:
        cmd = [str(simboard), "--uart-fd", str(fd), "--speed", repr(float(self.speed))]
        if not self.imu:
            cmd.append("--no-imu")
        if not self.baro:
            cmd.append("--no-baro")
        if self.battery_V is not None:
            cmd += ["--battery", repr(float(self.battery_V))]
        if self.eeprom is not None:
            cmd += ["--eeprom", str(self.eeprom)]
        if self.stats_every_s:
            cmd += ["--stats-every", repr(float(self.stats_every_s))]
        if self.sensors == "model":
            cmd += ["--clock-every-us", str(CLOCK_EVERY_US)]
        return cmd + [str(elf)]

    def start(self, timeout_s: float = 10.0) -> str:
        """Build if stale, start the board; return the slave path to open."""
        images = ensure_built(firmware=self.elf is None)
        elf = self.elf or images.elf
        vehicle = None
        if self.sensors == "model" or self.battery_V is None:
            from rov_hil.model import load_vehicle

            vehicle = load_vehicle(self.vehicle_path)
            if self.battery_V is None:
                self.battery_V = vehicle.supply_V
        if self.sensors == "model":
            from rov_hil.sim.warm import load_law

            load_law(vehicle)  # before the board boots: its sensors must not wait for the model's first load
        if self.signing_key is not None:
            self._tmp = tempfile.TemporaryDirectory(prefix="simboard-")
            if self.eeprom is None:
                self.eeprom = Path(self._tmp.name) / "eeprom.bin"
            base = self.eeprom.read_bytes() if self.eeprom.exists() else None
            write_image(self.eeprom, signing_key=self.signing_key, base=base)
        self.pty = PtyPair(self.baud)
        master = self.pty.master
        os.set_blocking(master, True)  # simboard sets its own mode
        self._stderr = tempfile.TemporaryFile(mode="w+b")
        self.process = subprocess.Popen(self.command(images.simboard, elf, master), pass_fds=(master,),
                                        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._stderr,
                                        close_fds=True, bufsize=0)
        self.pty.close_master()  # simboard holds it now
        self.path = self.pty.path
        self._reader = threading.Thread(target=self._read_events, name="simboard-events", daemon=True)
        self._reader.start()
        if not self._ready.wait(timeout_s) or not self.alive:
            self.process.poll()
            raise UserError(f"the emulated board failed to start: {self.last_error() or 'no message'}")
        if self.sensors == "model":
            self._start_model(vehicle)
        elif self.sensors == "hil":
            self.send(f"sensors 0 0 -9.80665 0 0 0 0.18 0.05 -0.55 {DESK_PRESSURE_HPA:.2f} 20")
        return self.path

    def stop(self, timeout_s: float = 5.0) -> int | None:
        """Stop the board (quit, then SIGTERM, then SIGKILL), close the pty; its exit code."""
        self._stop.set()
        code = self._end_process(timeout_s, ask=lambda: self.send("quit"))
        for t in (self._feeder, self._reader):
            if t is not None:
                t.join(2.0)
        if self.process is not None and self.process.stdin is not None:
            try:
                self.process.stdin.close()
            except OSError:
                pass
        if self.pty is not None:
            self.pty.close()
        return code

    def __enter__(self) -> SimBoard:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    # --- control channel -------------------------------------------------------------------

    def send(self, line: str) -> None:
        """One control line to simboard (see simboard/src/simboard.c)."""
        if self.process is None or self.process.stdin is None:
            return
        with self._write_lock:
            self.process.stdin.write((line + "\n").encode())

    def hang(self) -> None:
        """Stop the CPU with interrupts off, as a hung loop would; the watchdog must reset it."""
        self.send("hang")

    def set_present(self, *, imu: bool | None = None, baro: bool | None = None) -> None:
        if imu is not None:
            self.send(f"imu {int(imu)}")
        if baro is not None:
            self.send(f"baro {int(baro)}")

    def set_battery(self, volts: float) -> None:
        self.battery_V = volts
        self.send(f"battery {volts:.4f}")

    def request_stats(self, timeout_s: float = 2.0) -> dict[str, float]:
        """A fresh stats line from simboard (UART, I2C and pin counters, achieved speed)."""
        with self._cond:
            before = self.record.stats.get("_n", 0)
        self.send("stats")
        with self._cond:
            self._cond.wait_for(lambda: self.record.stats.get("_n", 0) > before, timeout_s)
            return dict(self.record.stats)

    # --- the event channel -----------------------------------------------------------------

    @property
    def pins(self) -> list[PinEvent]:
        with self._cond:
            return list(self.record.pins)

    @property
    def levels(self) -> tuple[int, int, int]:
        return levels_from_pins(self._pins)

    @property
    def pin_state(self) -> int:
        return self._pins

    def contact_violations(self):
        """Every breach of the relay contact rules since power-on (rov_hil.simboard.relays.check_contacts;
        the pins' release at a chip reset is the hardware's and not counted)."""
        from rov_hil.simboard.relays import check_contacts

        with self._cond:
            pins = list(self.record.pins)
            resets = {t for t, _cause in self.record.resets}
        return check_contacts(pins, resets_us=resets)

    def wait_for(self, predicate, timeout_s: float) -> bool:
        """Wait until predicate(record) is true (evaluated at every event); False on timeout."""
        with self._cond:
            return self._cond.wait_for(lambda: predicate(self.record), timeout_s)

    def _read_events(self) -> None:
        out = self.process.stdout
        n_stats = 0
        for raw in iter(out.readline, b""):
            line = raw.decode("utf-8", "replace").strip()
            now = time.monotonic()
            self.recent_lines.append(line)
            parts = line.split()
            if not parts:
                continue
            kind = parts[0]
            with self._cond:
                rec = self.record
                try:
                    if kind == "pins":
                        ev = PinEvent(int(parts[1]), int(parts[2], 16), now)
                        rec.pins.append(ev)
                        self._pins = ev.pins
                    elif kind == "clock":
                        self.board_t_us = int(parts[1])
                        continue  # 200 a second: no need to wake the waiters
                    elif kind == "reset":
                        rec.resets.append((int(parts[1]), parts[2]))
                    elif kind == "hang":
                        rec.hangs.append(int(parts[1]))
                    elif kind == "uart":
                        rec.uart_baud = int(parts[2])
                    elif kind == "stats":
                        n_stats += 1
                        stats = {k: float(v) for k, v in (p.split("=", 1) for p in parts[1:])}
                        stats["_n"] = n_stats
                        rec.stats = stats
                    elif kind == "ready":
                        rec.ready_line = line
                        self._ready.set()
                    elif kind == "exit":
                        rec.exit_reason = line[5:]
                except (IndexError, ValueError):
                    pass  # a line we do not know: kept in recent_lines only
                self._cond.notify_all()
        self._ready.set()  # EOF: wake a start() that waits in vain

    # --- the model in the loop ---------------------------------------------------------------

    def _start_model(self, vehicle) -> None:
        from rov_hil.model import Simulator, initial_state
        from rov_hil.sim.sensors import SensorNoise, SensorSuite

        self.model = Simulator(vehicle, dt_s=MODEL_STEP_S, state=initial_state((0.0, 0.0, 1.0)))
        self._suite = SensorSuite(vehicle, SensorNoise.ideal() if self.no_noise else None, self.seed)
        self._model_lock = threading.Lock()
        self._feeder = threading.Thread(target=self._feed, name="simboard-model", daemon=True)
        self._feeder.start()

    def model_snapshot(self):
        """The simulated vehicle's true state (what the water does), or None without a model."""
        if self.model is None:
            return None
        with self._model_lock:
            return self.model.snapshot()

    def _feed(self) -> None:
        """Step the model to the board's clock (not the wall's: a loaded machine may run the
        board slower than real time, and the water must keep the firmware's time), its
        thrusters on the relay pins, and write what the sensors would measure."""
        sim, suite = self.model, self._suite
        next_sensor = 0.0
        seen = 0  # pin events applied
        while not self._stop.is_set() and self.alive:
            target = self.board_t_us / 1e6
            with self._cond:
                events = self.record.pins[seen:]
            seen += len(events)
            with self._model_lock:
                if target - sim.t_s > 0.25:  # we stalled: skip ahead, never race
                    sim.t_s = target - MODEL_STEP_S
                for ev in events:
                    # The relays switch at the pin write's time, inside the coming step.
                    at_s = ev.t_us / 1e6
                    while sim.t_s + MODEL_STEP_S <= at_s:
                        sim.step()
                    sim.set_levels(levels_from_pins(ev.pins), at_s=max(at_s, sim.t_s))
                while sim.t_s + MODEL_STEP_S <= target + 1e-9:
                    sim.step()
                snap = sim.snapshot() if sim.t_s >= next_sensor else None
            if snap is not None:
                next_sensor = snap.t_s + SENSOR_PERIOD_S
                acc = suite.accel_m_s2(snap)
                gyro = suite.gyro_rad_s(snap)
                mag = suite.mag_gauss(snap)
                press = suite.scaled_pressure2(snap, 0).press_abs_hPa
                try:
                    self.send("sensors " + " ".join(f"{v:.6g}" for v in (*acc, *gyro, *mag)) + f" {press:.3f} 20")
                    self.sensor_lines += 1
                except OSError:
                    return
            time.sleep(min(MODEL_STEP_S, SENSOR_PERIOD_S) / self.speed)


def board_link(*, connect_timeout_s: float = 10.0, tlog=None, udp_out=None, heartbeat: bool = True,
               signing_key: bytes | None = None, link_baud: int | None = None, board_key: bytes | None = None,
               **board_options):
    """A SimBoard and a VehicleLink to it, connected (first heartbeat received).

        with board_link() as (board, link): ...

    signing_key signs the link's side; board_key boots the board with that key in EEPROM."""
    import contextlib

    from rov_hil.link.vehicle_link import VehicleLink

    @contextlib.contextmanager
    def _cm():
        if board_key is not None:
            board_options["signing_key"] = board_key
        with SimBoard(**board_options) as board:
            link = VehicleLink.open(board.path, link_baud or board.baud, tlog=tlog, udp_out=udp_out,
                                    heartbeat_period_s=(1.0 / board.speed) if heartbeat else None,
                                    signing_key=signing_key)
            try:
                link.wait_heartbeat(connect_timeout_s)
                yield board, link
            finally:
                link.close()

    return _cm()
