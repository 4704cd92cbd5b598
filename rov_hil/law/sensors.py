"""What the board's sensors measure: the true state plus each sensor's noise, message by message.

Each function takes one vehicle's noise stream (rov_hil.law.noise) and draws its noise in the
order the message lists its fields, so that every runner of the telemetry plan (firmware_sim,
`hil sim`, a batch) draws the same numbers for the same seed. A sensor whose sigma is 0 draws
nothing. The plan (which message when) is rov_hil.sim.sensors.TelemetryPlan's; the integer
units of the wire are the records' (rov_hil.telemetry).
"""

from __future__ import annotations

from rov_hil.core.depth import pressure_from_depth_hPa
from rov_hil.core.floats import wrap
from rov_hil.core.jit import jitable, kernel
from rov_hil.law.noise import draw


@jitable
def vector(r, sigma, x, y, z):
    """A three-axis sensor: each axis plus its own draw, x first."""
    return x + draw(r, sigma), y + draw(r, sigma), z + draw(r, sigma)


@jitable
def attitude(r, attitude_sigma, gyro_sigma, roll, pitch, yaw, p, q, rr, bias_p, bias_q, bias_r):
    """ATTITUDE: the attitude estimate (heading wrapped) and the gyro rates with their bias."""
    roll, pitch, yaw = vector(r, attitude_sigma, roll, pitch, yaw)
    p, q, rr = vector(r, gyro_sigma, p + bias_p, q + bias_q, rr + bias_r)
    return roll, pitch, wrap(yaw), p, q, rr


@jitable
def imu(r, accel_sigma, gyro_sigma, mag_sigma, fx, fy, fz, p, q, rr, bias_p, bias_q, bias_r, mx, my, mz):
    """SCALED_IMU: specific force, gyro rates with their bias, and the magnetic field, in body axes."""
    fx, fy, fz = vector(r, accel_sigma, fx, fy, fz)
    p, q, rr = vector(r, gyro_sigma, p + bias_p, q + bias_q, rr + bias_r)
    mx, my, mz = vector(r, mag_sigma, mx, my, mz)
    return fx, fy, fz, p, q, rr, mx, my, mz


@jitable
def pressure_hPa(r, sigma, depth_m):
    """SCALED_PRESSURE2's absolute pressure at a depth."""
    return pressure_from_depth_hPa(depth_m) + draw(r, sigma)


@jitable
def position(r, position_sigma, velocity_sigma, north, east, down, vn, ve, vd):
    """LOCAL_POSITION_NED: the positioning source's position and ground velocity."""
    north, east, down = vector(r, position_sigma, north, east, down)
    vn, ve, vd = vector(r, velocity_sigma, vn, ve, vd)
    return north, east, down, vn, ve, vd


@jitable
def supply_V(r, sigma, volts):
    """SYS_STATUS's battery voltage."""
    return volts + draw(r, sigma)


# -- the entry points Python calls (one vehicle j of an array of streams) ----------------------


@kernel
def vector_of(streams, j, sigma, x, y, z):
    return vector(streams[j], sigma, x, y, z)


@kernel
def attitude_of(streams, j, attitude_sigma, gyro_sigma, roll, pitch, yaw, p, q, rr, bias_p, bias_q, bias_r):
    return attitude(streams[j], attitude_sigma, gyro_sigma, roll, pitch, yaw, p, q, rr, bias_p, bias_q, bias_r)


@kernel
def imu_of(streams, j, accel_sigma, gyro_sigma, mag_sigma, fx, fy, fz, p, q, rr, bias_p, bias_q, bias_r, mx, my, mz):
    return imu(streams[j], accel_sigma, gyro_sigma, mag_sigma, fx, fy, fz, p, q, rr, bias_p, bias_q, bias_r, mx, my,
               mz)


@kernel
def pressure_of(streams, j, sigma, depth_m):
    return pressure_hPa(streams[j], sigma, depth_m)


@kernel
def position_of(streams, j, position_sigma, velocity_sigma, north, east, down, vn, ve, vd):
    return position(streams[j], position_sigma, velocity_sigma, north, east, down, vn, ve, vd)


@kernel
def supply_of(streams, j, sigma, volts):
    return supply_V(streams[j], sigma, volts)


__all__ = ["attitude", "attitude_of", "imu", "imu_of", "position", "position_of", "pressure_hPa", "pressure_of",
           "supply_V", "supply_of", "vector", "vector_of"]
