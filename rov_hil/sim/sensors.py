"""What the vehicle reports: sensor emulation and the telemetry plan of ROV-LINK.md.

Shared by the emulated firmware and `hil sim`, so a headless simulated flight and a flight
over the serial link carry the same messages, rates, units and noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rov_hil.core.attitude import ned_to_body
from rov_hil.law import sensors
from rov_hil.law.noise import streams as noise_streams
from rov_hil.model.simulator import SimSnapshot
from rov_hil.model.vehicle import Vehicle
from rov_hil.telemetry import (
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_MODE_FLAG_SAFETY_ARMED,
    MAV_TYPE_SUBMARINE,
    Altitude,
    Attitude,
    Heartbeat,
    LocalPositionNed,
    Record,
    ScaledImu,
    ScaledPressure2,
    ServoOutputRaw,
    SysStatus,
    VfrHud,
    depth_from_pressure_m,
    level_to_servo_us,
)

G0_M_S2 = 9.80665  # 1 G for the mG unit of SCALED_IMU
# Earth field in NED at the AMC pool (Launceston, Tasmania): ~0.58 gauss, inclination -72 deg.
EARTH_FIELD_NED_GAUSS = (0.18, 0.05, -0.55)

# message -> rate [Hz] (ROV-LINK.md). SERVO_OUTPUT_RAW is also sent at every relay change.
TELEMETRY_RATES_HZ: dict[str, float] = {
    "HEARTBEAT": 1.0,
    "ATTITUDE": 50.0,
    "SCALED_IMU": 50.0,
    "SCALED_PRESSURE2": 10.0,
    "LOCAL_POSITION_NED": 10.0,
    "SERVO_OUTPUT_RAW": 50.0,
    "SYS_STATUS": 1.0,
    "VFR_HUD": 5.0,
    "ALTITUDE": 10.0,
}


@dataclass(frozen=True)
class SensorNoise:
    """One-sigma white noise of each sensor (set to zero for ideal sensors)."""

    accel_m_s2: float = 0.03
    gyro_rad_s: float = 0.002
    mag_gauss: float = 0.003
    attitude_rad: float = 0.002
    pressure_hPa: float = 0.08
    position_m: float = 0.01
    velocity_m_s: float = 0.01
    voltage_V: float = 0.02

    @classmethod
    def ideal(cls) -> SensorNoise:
        return cls(0, 0, 0, 0, 0, 0, 0, 0)


@dataclass(frozen=True)
class VehicleStatus:
    """Firmware state that goes into HEARTBEAT and SYS_STATUS."""

    armed: bool
    custom_mode: int
    system_status: int
    supply_V: float
    current_A: float = 0.0
    errors_comm: int = 0
    drop_rate_comm: int = 0
    sensors: tuple[int, int, int] = (0, 0, 0)  # SYS_STATUS present, enabled, health bits
    home_depth_m: float = 0.0  # HOME_POSITION's depth: ALTITUDE's relative altitude is to it


class SensorSuite:
    """Turns plant snapshots into the integer-unit messages of the real electronics; the noise
    is the law's (rov_hil.law.sensors), drawn from this vehicle's own stream."""

    def __init__(self, vehicle: Vehicle, noise: SensorNoise | None = None, seed: int | None = 0) -> None:
        self.noise = noise or SensorNoise()
        self._streams = noise_streams([seed])
        self.gyro_bias_rad_s = gyro_bias(vehicle)
        self.last_depth_m: float | None = None  # of the last pressure sample

    def gyro_rad_s(self, snap: SimSnapshot) -> tuple[float, float, float]:
        b = self.gyro_bias_rad_s
        p, q, r = snap.nu[3:6]
        return sensors.vector_of(self._streams, 0, self.noise.gyro_rad_s, p + b[0], q + b[1], r + b[2])

    def attitude(self, snap: SimSnapshot, time_boot_ms: int) -> Attitude:
        n, b = self.noise, self.gyro_bias_rad_s
        return Attitude(time_boot_ms, *sensors.attitude_of(self._streams, 0, n.attitude_rad, n.gyro_rad_s,
                                                            *snap.euler_rad, *snap.nu[3:6], *b))

    def accel_m_s2(self, snap: SimSnapshot) -> tuple[float, float, float]:
        return sensors.vector_of(self._streams, 0, self.noise.accel_m_s2, *snap.specific_force_body_m_s2)

    def mag_gauss(self, snap: SimSnapshot) -> tuple[float, float, float]:
        return sensors.vector_of(self._streams, 0, self.noise.mag_gauss, *_field_body(snap))

    def scaled_imu(self, snap: SimSnapshot, time_boot_ms: int) -> ScaledImu:
        n, b = self.noise, self.gyro_bias_rad_s
        v = sensors.imu_of(self._streams, 0, n.accel_m_s2, n.gyro_rad_s, n.mag_gauss, *snap.specific_force_body_m_s2,
                           *snap.nu[3:6], *b, *_field_body(snap))
        return ScaledImu(
            time_boot_ms,
            *(_clamp16(round(a / G0_M_S2 * 1000.0)) for a in v[0:3]),
            *(_clamp16(round(g * 1000.0)) for g in v[3:6]),
            *(_clamp16(round(m * 1000.0)) for m in v[6:9]),
        )

    def scaled_pressure2(self, snap: SimSnapshot, time_boot_ms: int) -> ScaledPressure2:
        press = sensors.pressure_of(self._streams, 0, self.noise.pressure_hPa, snap.position_ned_m[2])
        self.last_depth_m = depth_from_pressure_m(press)
        return ScaledPressure2(time_boot_ms, press, 0.0, 2000)

    def depth_m(self, snap: SimSnapshot) -> float:
        """The depth of the last pressure sample, as the board computes it (the truth before
        the first sample): no noise drawn of its own, so adding a message that reports depth
        leaves every other sample of a seeded flight as it was."""
        return self.last_depth_m if self.last_depth_m is not None else snap.position_ned_m[2]

    def local_position(self, snap: SimSnapshot, time_boot_ms: int) -> LocalPositionNed:
        n = self.noise
        return LocalPositionNed(time_boot_ms, *sensors.position_of(self._streams, 0, n.position_m, n.velocity_m_s,
                                                                    *snap.position_ned_m, *snap.velocity_ned_m_s))

    def supply_mV(self, supply_V: float) -> int:
        return max(0, round(sensors.supply_of(self._streams, 0, self.noise.voltage_V, float(supply_V)) * 1000.0))


def gyro_bias(vehicle: Vehicle) -> tuple[float, float, float]:
    """The gyro's constant bias [rad/s] (the vehicle file's gyro_bias effect)."""
    fx = vehicle.effects
    return (fx.get("gyro_bias", "p_rad_s"), fx.get("gyro_bias", "q_rad_s"), fx.get("gyro_bias", "r_rad_s"))


def _field_body(snap: SimSnapshot) -> tuple[float, float, float]:
    """The Earth's field in body axes at the snapshot's attitude."""
    return ned_to_body(*EARTH_FIELD_NED_GAUSS, *snap.euler_rad)


def _clamp16(v: int) -> int:
    return max(-32768, min(32767, int(v)))


def heartbeat(status: VehicleStatus) -> Heartbeat:
    """The vehicle's HEARTBEAT for its current state."""
    base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED if status.armed else 0)
    return Heartbeat(MAV_TYPE_SUBMARINE, MAV_AUTOPILOT_ARDUPILOTMEGA, base, status.custom_mode, status.system_status)


def altitude(time_usec: int, depth_m: float, home_depth_m: float) -> Altitude:
    """ALTITUDE for a submarine: every altitude is minus a depth (the surface is the local
    origin and the sea level); relative is to home."""
    return Altitude(time_usec, -depth_m, -depth_m, -depth_m, home_depth_m - depth_m)


def servo_output(levels, time_usec: int) -> ServoOutputRaw:
    """SERVO_OUTPUT_RAW of relay levels: 1100 / 1500 / 1900 us only."""
    return ServoOutputRaw(time_usec, tuple(level_to_servo_us(lv) for lv in levels) + (0,) * 5)


class TelemetryPlan:
    """Which messages are due at a vehicle time, at the rates of ROV-LINK.md."""

    def __init__(self, rates_hz: dict[str, float] | None = None, has_position: bool = True) -> None:
        self.rates_hz = dict(rates_hz or TELEMETRY_RATES_HZ)
        if not has_position:
            self.rates_hz.pop("LOCAL_POSITION_NED", None)
        self._next_s = dict.fromkeys(self.rates_hz, 0.0)

    def set_rate(self, name: str, rate_hz: float) -> None:
        """A message of the plan at another rate (0: not sent); its next slot is the next due()."""
        if name not in self.rates_hz:
            raise KeyError(name)
        self.rates_hz[name] = rate_hz
        self._next_s[name] = 0.0

    def due(self, t_s: float) -> list[str]:
        """Names of the messages due at t_s (each advances to its next slot)."""
        out = []
        for name, rate in self.rates_hz.items():
            if rate > 0 and t_s + 1e-9 >= self._next_s[name]:
                out.append(name)
                # Stay on the grid of the vehicle clock; skip missed slots instead of bursting.
                nxt = self._next_s[name] + 1.0 / rate
                if nxt <= t_s:
                    nxt = t_s + 1.0 / rate
                self._next_s[name] = nxt
        return out

    def line_share(self, baud: int, frame_bytes: dict[str, int]) -> float:
        """Fraction of a UART line (10 bits a byte) this plan uses, given frame sizes."""
        bytes_per_s = sum(rate * frame_bytes[name] for name, rate in self.rates_hz.items())
        return bytes_per_s * 10.0 / baud


def vehicle_records(names: list[str], snap: SimSnapshot, status: VehicleStatus, sensors: SensorSuite) -> list[Record]:
    """Build the due messages from one snapshot, in ROV-LINK.md's units."""
    t_ms = int(round(snap.t_s * 1000.0))
    t_us = int(round(snap.t_s * 1e6))
    out: list[Record] = []
    for name in names:
        if name == "HEARTBEAT":
            out.append(heartbeat(status))
        elif name == "ATTITUDE":
            out.append(sensors.attitude(snap, t_ms))
        elif name == "SCALED_IMU":
            out.append(sensors.scaled_imu(snap, t_ms))
        elif name == "SCALED_PRESSURE2":
            out.append(sensors.scaled_pressure2(snap, t_ms))
        elif name == "LOCAL_POSITION_NED":
            out.append(sensors.local_position(snap, t_ms))
        elif name == "SERVO_OUTPUT_RAW":
            out.append(servo_output(snap.relay_levels, t_us))
        elif name == "SYS_STATUS":
            out.append(
                SysStatus(
                    sensors.supply_mV(status.supply_V),
                    round(status.current_A * 100),
                    status.errors_comm,
                    status.drop_rate_comm,
                    *status.sensors,
                )
            )
        elif name == "ALTITUDE":
            out.append(altitude(t_us, sensors.depth_m(snap), status.home_depth_m))
        elif name == "VFR_HUD":
            heading = round(math.degrees(snap.euler_rad[2])) % 360
            speed = math.hypot(snap.velocity_ned_m_s[0], snap.velocity_ned_m_s[1])
            out.append(VfrHud(heading, -snap.position_ned_m[2], speed, -snap.velocity_ned_m_s[2], 0, 0.0))
    return out
