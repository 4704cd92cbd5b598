"""Hardware in the loop: the real board, no water. The PC runs the 6-DOF model.

Each update() the bridge
- reads the board's relay states from its SERVO_OUTPUT_RAW (1100/1500/1900 us -> -1/0/1)
  and puts them on the simulated relays (which then follow after the vehicle's contact
  delay, as the real ones would),
- steps the model up to the wall clock (200 Hz steps, real time),
- sends HIL_SENSOR at `sensor_rate_hz` (IMU in m/s^2, rad/s, gauss, abs_pressure in hPa,
  fields_updated set), from the same sensor emulation as the emulated firmware and
  `hil sim` (rov_hil.sim.sensors.SensorSuite: noise, gyro bias).

HIL_SENSOR is 76 bytes: 50 Hz is a third of the PC-to-board direction of a 115200 line,
leaving the rest for MANUAL_CONTROL, commands and parameters.

The emulated firmware plays the board with `--hil-sensors` (rov_hil.link.pty_pair.SimVehicle(
hil_sensors=True)): its own plant is off and it reports what it reads from HIL_SENSOR.
"""

from __future__ import annotations

import time

from rov_hil.errors import UserError
from rov_hil.link.vehicle_link import VehicleLink
from rov_hil.model import SimSnapshot, Simulator, Vehicle, initial_state
from rov_hil.sim.sensors import SensorNoise, SensorSuite
from rov_hil.sim.warm import load_law
from rov_hil.telemetry import HilSensor, ServoOutputRaw

START_DEPTH_M = 1.0
MAX_CATCHUP_S = 0.25  # after a stall longer than this, the model skips ahead rather than racing


class HilBridge:
    def __init__(self, link: VehicleLink, vehicle: Vehicle, *, sensor_rate_hz: float = 50.0,
                 seed: int | None = 0, noise: SensorNoise | None = None, speed: float = 1.0) -> None:
        self.link = link
        load_law(vehicle)  # before the model's clock starts: it must not wait for the first load
        self.sim = Simulator(vehicle, state=initial_state((0.0, 0.0, START_DEPTH_M)))
        self.sensors = SensorSuite(vehicle, noise, seed)
        self.sensor_period_s = 1.0 / sensor_rate_hz
        self.speed = speed
        self._wall0: float | None = None
        self._next_sensor_s = 0.0
        self.levels: tuple[int, ...] = (0,) * len(vehicle.thrusters)
        self.sensor_messages = 0
        self.servo_updates = 0
        self.skipped_s = 0.0

    def on_frame(self, frame) -> None:
        """Feed every frame read from the link (e.g. from the consumer's poll loop)."""
        rec = frame.record
        if isinstance(rec, ServoOutputRaw) and frame.src_system == self.link.target_system:
            levels = rec.levels
            self.servo_updates += 1
            if levels != self.levels:
                self.levels = levels
                self.sim.set_levels(levels)

    def update(self, frames=()) -> None:
        """Take in frames just polled, advance the model to now, send HIL_SENSOR when due."""
        for f in frames:
            self.on_frame(f)
        now = time.monotonic()
        if self._wall0 is None:
            self._wall0 = now
        target = (now - self._wall0) * self.speed + self.skipped_s
        if target - self.sim.t_s > MAX_CATCHUP_S:
            lag = target - self.sim.t_s - self.sim.dt_s
            self.skipped_s -= lag
            target -= lag
        while self.sim.t_s + self.sim.dt_s <= target + 1e-9:
            self.sim.step()
            if self.sim.t_s + 1e-9 >= self._next_sensor_s:
                self._next_sensor_s += self.sensor_period_s
                if self._next_sensor_s <= self.sim.t_s:
                    self._next_sensor_s = self.sim.t_s + self.sensor_period_s
                self._send_sensors()

    def _send_sensors(self) -> None:
        snap = self.sim.snapshot()
        s = self.sensors
        press = s.scaled_pressure2(snap, 0).press_abs_hPa  # depth -> hPa, with the sensor's noise
        self.link.send(HilSensor(int(round(snap.t_s * 1e6)), s.accel_m_s2(snap), s.gyro_rad_s(snap), s.mag_gauss(snap),
                                 press, 20.0, 0x1FFF))
        self.sensor_messages += 1

    def snapshot(self) -> SimSnapshot:
        """The simulated vehicle's true state (what the water would be doing)."""
        return self.sim.snapshot()

    def run(self, duration_s: float, on_frames=None) -> None:
        """Drive the loop by itself for duration_s (poll, update; on_frames(frames) each pass)."""
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            frames = self.link.poll(min(0.005, self.sensor_period_s / 2))
            self.update(frames)
            if on_frames is not None:
                on_frames(frames)


class BridgedLink:
    """A Link whose poll() also drives a HilBridge, for consumers that own the poll loop
    (the console): everything else is the wrapped VehicleLink's."""

    def __init__(self, link: VehicleLink, bridge: HilBridge) -> None:
        self._link = link
        self.bridge = bridge

    def poll(self, timeout_s: float = 0.05):
        # Short waits keep the model and HIL_SENSOR on time whatever the consumer asks.
        try:
            frames = self._link.poll(min(timeout_s, 0.01))
        except UserError:  # the port went away: the water goes on (HIL_SENSOR is dropped meanwhile)
            self.bridge.update(())
            raise
        self.bridge.update(frames)
        return frames

    def __getattr__(self, name):
        return getattr(self._link, name)
