"""Pty pairs and the emulated-firmware subprocess, for `hil run --sim` and for tests.

Which end gets what, and why:

    ground station  --pyserial-->  /dev/pts/N (slave)  ==pty==  master fd  <--os.read/write--  firmware_sim

- The ground station opens the SLAVE path through rov_hil.link.serial_port.SerialPort, exactly as it
  opens /dev/ttyACM0: pyserial, exclusive lock, termios, the same reads and writes. That is
  the code under test and the code users run against real boards, so it gets the real tty.
- The emulated firmware gets the MASTER fd, inherited by the subprocess (`--port fd:N`). It
  is the far end of the wire: on hardware that end is the board's UART, which is no tty on
  the PC either. The firmware paces its own writes (a pty ignores the baud rate) and, as
  the master shares the slave's termios, it can even see which baud the ground station
  set, and garble the line when it differs from its own, as a real UART at the wrong rate.

Rejected: giving the firmware the slave path and wrapping the master fd in an adapter on
the ground-station side (the ground station would then not use the serial code path users
run), and two pty pairs bridged by a relay thread (extra latency and a moving part). The
firmware still accepts a device path (`--port /dev/pts/N`) for use with any real port.

The parent keeps its own slave fd open for the life of the pair, so the firmware never sees
the line close (EIO) between one ground-station connection and the next. When the parent
goes away the firmware exits (it watches its parent and asks for SIGTERM on its death).
"""

from __future__ import annotations

import contextlib
import os
import select
import subprocess
import sys
import tempfile
import termios
import time
import tty
from pathlib import Path

from rov_hil.errors import UserError

_PROJECT_ROOT = Path(__file__).resolve().parents[2]  # the folder holding rov_hil/


def _baud_constant(baud: int) -> int | None:
    return getattr(termios, f"B{baud}", None)


class PtyPair:
    """A raw pty pair: `master` fd (the far end) and `path`, the slave device to open."""

    def __init__(self, baud: int | None = 115200) -> None:
        self.master, self._slave = os.openpty()
        for fd in (self.master, self._slave):
            tty.setraw(fd)
        const = _baud_constant(baud) if baud else None
        if const is not None:
            attrs = termios.tcgetattr(self._slave)
            attrs[4] = attrs[5] = const
            termios.tcsetattr(self._slave, termios.TCSANOW, attrs)
        self.path = os.ttyname(self._slave)
        os.set_blocking(self.master, False)

    def read_master(self, max_bytes: int = 65536) -> bytes:
        """What the slave side wrote (non-blocking; b"" when nothing)."""
        try:
            return os.read(self.master, max_bytes)
        except (BlockingIOError, OSError):
            return b""

    def write_master(self, data: bytes) -> int:
        try:
            return os.write(self.master, data)
        except (BlockingIOError, OSError):
            return 0

    def close_master(self) -> None:
        if self.master >= 0:
            os.close(self.master)
            self.master = -1

    def close(self) -> None:
        self.close_master()
        if self._slave >= 0:
            os.close(self._slave)
            self._slave = -1

    def __enter__(self) -> PtyPair:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class ChildProcess:
    """A vehicle process on the far end of a pty: its pid, whether it lives, what it said on
    stderr. The class using it sets self.process (a Popen) and self._stderr (a temp file)."""

    process: subprocess.Popen | None = None
    _stderr = None

    @property
    def pid(self) -> int | None:
        return self.process.pid if self.process else None

    @property
    def alive(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def stderr_text(self) -> str:
        if self._stderr is None:
            return ""
        pos = self._stderr.tell()
        self._stderr.seek(0)
        text = self._stderr.read().decode("utf-8", "replace")
        self._stderr.seek(pos)
        return text

    def last_error(self) -> str:
        lines = [ln for ln in self.stderr_text().splitlines() if ln.strip()]
        return lines[-1] if lines else ""

    def _end_process(self, timeout_s: float, ask=None) -> int | None:
        """End the child and return its exit code: ask() first when given (a polite quit that
        raises OSError or TimeoutExpired when it does not work), then SIGTERM, then SIGKILL,
        each wait bounded by timeout_s."""
        if self.process is None:
            return None
        if self.process.poll() is None:
            try:
                if ask is None:
                    raise subprocess.TimeoutExpired("", 0)
                ask()
                self.process.wait(timeout_s)
            except (OSError, subprocess.TimeoutExpired):
                self.process.terminate()
                try:
                    self.process.wait(timeout_s)
                except subprocess.TimeoutExpired:
                    self.process.kill()
                    self.process.wait(timeout_s)
        return self.process.returncode


class SimVehicle(ChildProcess):
    """The emulated firmware on a pty pair, as a context manager.

        with SimVehicle(speed=5) as sim:
            link = VehicleLink.open(sim.path, sim.baud, heartbeat_period_s=1 / sim.speed)

    `path` is the slave device to open like a real port. Options map to firmware_sim's:
    baud, speed, vehicle (file), seed, hil_sensors, no_noise, params {NAME: value},
    signing_key (a key file written by `hil keygen`, or the 32 key bytes, which are then
    written to an owner-only temporary key file), extra_args.
    """

    def __init__(self, *, baud: int = 115200, speed: float = 1.0, vehicle: str | Path | None = None,
                 seed: int = 0, hil_sensors: bool = False, no_noise: bool = False,
                 params: dict[str, float] | None = None, signing_key: bytes | str | Path | None = None,
                 extra_args: tuple[str, ...] = (), python: str = sys.executable,
                 stats_json: str | Path | None = None) -> None:
        self.baud = baud
        self.speed = speed
        self.vehicle = vehicle
        self.seed = seed
        self.hil_sensors = hil_sensors
        self.no_noise = no_noise
        self.params = dict(params or {})
        self.signing_key = signing_key
        self.extra_args = tuple(extra_args)
        self.python = python
        self.stats_json = str(stats_json) if stats_json else None
        self.pty: PtyPair | None = None
        self.process: subprocess.Popen | None = None
        self._stderr = None
        self._key_dir: tempfile.TemporaryDirectory | None = None
        self.path = ""

    def _key_file(self) -> str | None:
        key = self.signing_key
        if key is None or key == b"" or key == "":
            return None
        if isinstance(key, (bytes, bytearray)):
            if self._key_dir is None:
                self._key_dir = tempfile.TemporaryDirectory(prefix="rov-hil-key-")
            path = Path(self._key_dir.name) / "signing.key"
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            with os.fdopen(fd, "w") as f:
                f.write(bytes(key).hex() + "\n")
            return str(path)
        return str(key)

    def command(self, port_arg: str) -> list[str]:
        cmd = [self.python, "-m", "rov_hil.firmware_sim", "--port", port_arg, "--baud", str(self.baud),
               "--speed", repr(float(self.speed)), "--seed", str(self.seed)]
        if self.vehicle is not None:
            cmd += ["--vehicle", str(self.vehicle)]
        if self.hil_sensors:
            cmd.append("--hil-sensors")
        if self.no_noise:
            cmd.append("--no-noise")
        for name, value in self.params.items():
            cmd += ["--param", f"{name}={value}"]
        key_file = self._key_file()
        if key_file:
            cmd += ["--signing-key", key_file]
        if self.stats_json:
            cmd += ["--stats-json", self.stats_json]
        return cmd + list(self.extra_args)

    # How long start() waits for the firmware to serve: its first start on a machine compiles
    # the onboard law (about 15 s on 2 cores; cached for every later start, about 1 s).
    READY_TIMEOUT_S = 180.0
    READY_NOTICE_S = 3.0

    def start(self) -> str:
        """Start the firmware and wait until it serves; return the slave path to open.
        Raises UserError if it dies or never says it is ready."""
        self.pty = PtyPair(self.baud)
        master = self.pty.master
        os.set_blocking(master, True)  # the firmware sets its own mode
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(_PROJECT_ROOT), env.get("PYTHONPATH", "")) if p)
        self._stderr = tempfile.TemporaryFile(mode="w+b")
        ready_r, ready_w = os.pipe()
        try:
            self.process = subprocess.Popen(
                self.command(f"fd:{master}") + ["--ready-fd", str(ready_w)], pass_fds=(master, ready_w),
                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=self._stderr, env=env, close_fds=True)
            os.close(ready_w)
            ready_w = -1
            self.pty.close_master()  # the firmware holds it now
            self.path = self.pty.path
            self._wait_ready(ready_r)
        finally:
            os.close(ready_r)
            if ready_w >= 0:
                os.close(ready_w)
        return self.path

    def _wait_ready(self, ready_r: int) -> None:
        """Block until the firmware writes its ready byte (or dies), saying once on stderr why
        a start takes long: the pilot would otherwise look at a silent terminal."""
        start = time.monotonic()
        noticed = False
        while True:
            waited = time.monotonic() - start
            if waited > self.READY_TIMEOUT_S:
                self.stop()
                raise UserError(f"the emulated firmware did not start within {self.READY_TIMEOUT_S:g} s")
            ready, _, _ = select.select([ready_r], [], [], 0.1)
            if ready:
                if os.read(ready_r, 1) == b"R":
                    return
                self.process.wait(5.0)  # the pipe closed without a byte: it has ended
                why = self.last_error() or "no message"
                self.stop()
                raise UserError(f"the emulated firmware failed to start: {why}")
            if not noticed and waited > self.READY_NOTICE_S:
                print("starting the emulated firmware (a first start compiles the onboard law: "
                      "about 15 s, once)", file=sys.stderr, flush=True)
                noticed = True

    def stop(self, timeout_s: float = 5.0) -> int | None:
        """Stop the firmware (SIGTERM, then SIGKILL) and close the pty; return its exit code."""
        code = self._end_process(timeout_s)
        if self.pty is not None:
            self.pty.close()
        return code

    def __enter__(self) -> SimVehicle:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None
        if self._key_dir is not None:
            self._key_dir.cleanup()
            self._key_dir = None


class UnpluggableLine:
    """A serial device that can be unplugged and plugged back, in front of a SimVehicle.

        with SimVehicle(speed=5) as sim, UnpluggableLine(sim.path, tmp / "ttyROV") as line:
            link = VehicleLink.open(line.path)        # the stable path, e.g. /dev/ttyACM0
            line.unplug()    # the device vanishes: reads on it fail (EIO), the path is gone
            line.plug()      # a NEW device node appears at the same path, as after a
                             # USB re-enumeration (a udev symlink points at it)

    A relay thread carries bytes between the firmware's pty and the current device's pty;
    while unplugged nothing crosses in either direction and the firmware runs on alone, as
    a board does when its cable is pulled.
    """

    def __init__(self, target: str, link_path: str | Path, baud: int = 115200) -> None:
        import threading

        from rov_hil.link.serial_port import SerialPort

        self.path = str(link_path)
        self.baud = baud
        self._far = SerialPort(target, baud)
        self._device: PtyPair | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.unplugs = 0
        self.unheard = bytearray()  # what the firmware sent while unplugged (the first MB)
        self.plug()
        self._thread = threading.Thread(target=self._relay, name="unpluggable-line", daemon=True)
        self._thread.start()

    @property
    def plugged(self) -> bool:
        return self._device is not None

    def plug(self) -> None:
        """A fresh device node at `path` (an atomic symlink swap)."""
        with self._lock:
            if self._device is not None:
                return
            dev = PtyPair(self.baud)
            tmp = f"{self.path}.new"
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            os.symlink(dev.path, tmp)
            os.replace(tmp, self.path)
            self._device = dev

    def unplug(self) -> None:
        """The device vanishes: its node closes (the other side's reads fail) and the path goes."""
        with self._lock:
            dev, self._device = self._device, None
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.path)
            if dev is not None:
                dev.close()
                self.unplugs += 1

    def _relay(self) -> None:
        import select as _select

        far = self._far
        while not self._stop.is_set():
            with self._lock:
                dev = self._device
                fds = [far.fileno()] + ([dev.master] if dev is not None else [])
            try:
                ready, _, _ = _select.select(fds, [], [], 0.02)
            except (OSError, ValueError):
                continue
            with self._lock:
                dev = self._device
                if far.fileno() in ready:
                    try:
                        data = far.read(65536)
                    except Exception:
                        return
                    if data and dev is not None:
                        _write_all(dev.master, data)
                    elif data and len(self.unheard) < 1_000_000:
                        self.unheard += data
                if dev is not None and dev.master in ready:
                    data = dev.read_master()
                    if data:
                        with contextlib.suppress(Exception):
                            far.write(data)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.unplug()
        self._far.close()

    def __enter__(self) -> UnpluggableLine:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _write_all(fd: int, data: bytes, timeout_s: float = 0.5) -> None:
    """Write everything to a non-blocking fd unless it stays full (then the rest is lost)."""
    end = time.monotonic() + timeout_s
    view = memoryview(data)
    while view and time.monotonic() < end:
        try:
            n = os.write(fd, view)
        except BlockingIOError:
            time.sleep(0.001)
            continue
        except OSError:
            return
        view = view[n:]


@contextlib.contextmanager
def sim_link(*, connect_timeout_s: float = 10.0, tlog=None, udp_out=None, heartbeat: bool = True,
             signing_key: bytes | None = None, link_baud: int | None = None, signing_key_text: str | None = None,
             **sim_options):
    """A SimVehicle and a VehicleLink to it, connected (first heartbeat received).

        with sim_link(speed=5) as (sim, link): ...

    The GCS heartbeat is sent once a vehicle second (1 / speed wall seconds) unless
    heartbeat=False. link_baud opens the ground-station end at another baud than the
    firmware's (to emulate a wrong --baud). signing_key (32 bytes) signs the link's side;
    signing_key_text gives the firmware its key (hex or passphrase; a SimVehicle option
    signing_key, bytes or a key file, does the same).
    """
    from rov_hil.link.frame_codec import signing_key_from_text
    from rov_hil.link.vehicle_link import VehicleLink

    if signing_key_text is not None:
        sim_options["signing_key"] = signing_key_from_text(signing_key_text)
    with SimVehicle(**sim_options) as sim:
        link = VehicleLink.open(sim.path, link_baud or sim.baud, tlog=tlog, udp_out=udp_out,
                                heartbeat_period_s=(1.0 / sim.speed) if heartbeat else None,
                                signing_key=signing_key)
        try:
            link.wait_heartbeat(connect_timeout_s)
            yield sim, link
        finally:
            link.close()


def collect(link, wall_s: float, *, manual: tuple[float, float, float, float] | None = None,
            manual_period_s: float = 0.05, until=None) -> list:
    """Poll for wall_s seconds (or until until(frame) is true), sending MANUAL_CONTROL
    (x, y, z, r) every manual_period_s when given; return every frame read."""
    frames: list = []
    end = time.monotonic() + wall_s
    next_manual = 0.0
    while True:
        now = time.monotonic()
        if now >= end:
            break
        if manual is not None and now >= next_manual:
            link.manual_control(*manual)
            next_manual = now + manual_period_s
        got = link.poll(min(0.01, max(0.0, end - now)))
        frames.extend(got)
        if until is not None and any(until(f) for f in got):
            break
    return frames
