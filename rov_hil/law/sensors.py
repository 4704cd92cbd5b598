"""What the board's sensors measure: the true state plus each sensor's noise, message by message.

Each function takes one vehicle's noise stream (rov_hil.law.noise) and draws its noise in the
order the message lists its fields, so that every runner of the telemetry plan (firmware_sim,
`hil sim`, a batch) draws the same numbers for the same seed. A sensor whose sigma is 0 draws
nothing. `need` says which fields' values are read: the others still advance the stream (a
batch flying the onboard law reads the heading, the yaw rate, the depth and the position,
and skips computing the rest). The plan (which message when) is
rov_hil.sim.sensors.TelemetryPlan's; the integer units of the wire are the records'.
"""

from __future__ import annotations

from rov_hil.core.depth import pressure_from_depth_hPa
from rov_hil.core.floats import wrap
from rov_hil.core.jit import jitable, kernel
from rov_hil.law.noise import noise

ALL = (True, True, True, True, True, True, True, True, True)  # every field read (a message sent)


@jitable
def vector(r, sigma, x, y, z, need, first):
    """A three-axis sensor: each axis plus its own draw, x first (need[first:first + 3])."""
    return (x + noise(r, sigma, need[first]), y + noise(r, sigma, need[first + 1]),
            z + noise(r, sigma, need[first + 2]))


@jitable
def attitude(r, attitude_sigma, gyro_sigma, roll, pitch, yaw, p, q, rr, bias_p, bias_q, bias_r, need):
    """ATTITUDE: the attitude estimate (heading wrapped) and the gyro rates with their bias."""
    roll, pitch, yaw = vector(r, attitude_sigma, roll, pitch, yaw, need, 0)
    p, q, rr = vector(r, gyro_sigma, p + bias_p, q + bias_q, rr + bias_r, need, 3)
    return roll, pitch, wrap(yaw), p, q, rr


@jitable
def imu(r, accel_sigma, gyro_sigma, mag_sigma, fx, fy, fz, p, q, rr, bias_p, bias_q, bias_r, mx, my, mz, need):
    """SCALED_IMU: specific force, gyro rates with their bias, and the magnetic field, in body axes."""
    fx, fy, fz = vector(r, accel_sigma, fx, fy, fz, need, 0)
    p, q, rr = vector(r, gyro_sigma, p + bias_p, q + bias_q, rr + bias_r, need, 3)
    mx, my, mz = vector(r, mag_sigma, mx, my, mz, need, 6)
    return fx, fy, fz, p, q, rr, mx, my, mz


@jitable
def pressure_hPa(r, sigma, depth_m, needed):
    """SCALED_PRESSURE2's absolute pressure at a depth."""
    return pressure_from_depth_hPa(depth_m) + noise(r, sigma, needed)


@jitable
def position(r, position_sigma, velocity_sigma, north, east, down, vn, ve, vd, need):
    """LOCAL_POSITION_NED: the positioning source's position and ground velocity."""
    north, east, down = vector(r, position_sigma, north, east, down, need, 0)
    vn, ve, vd = vector(r, velocity_sigma, vn, ve, vd, need, 3)
    return north, east, down, vn, ve, vd


@jitable
def supply_V(r, sigma, volts, needed):
    """SYS_STATUS's battery voltage."""
    return volts + noise(r, sigma, needed)


# -- the entry points Python calls (one vehicle j of an array of streams, every field read) -----


@kernel
def vector_of(streams, j, sigma, x, y, z):
    return vector(streams[j], sigma, x, y, z, ALL, 0)


@kernel
def attitude_of(streams, j, attitude_sigma, gyro_sigma, roll, pitch, yaw, p, q, rr, bias_p, bias_q, bias_r):
    return attitude(streams[j], attitude_sigma, gyro_sigma, roll, pitch, yaw, p, q, rr, bias_p, bias_q, bias_r, ALL)


@kernel
def imu_of(streams, j, accel_sigma, gyro_sigma, mag_sigma, fx, fy, fz, p, q, rr, bias_p, bias_q, bias_r, mx, my, mz):
    return imu(streams[j], accel_sigma, gyro_sigma, mag_sigma, fx, fy, fz, p, q, rr, bias_p, bias_q, bias_r, mx, my,
               mz, ALL)


@kernel
def pressure_of(streams, j, sigma, depth_m):
    return pressure_hPa(streams[j], sigma, depth_m, True)


@kernel
def position_of(streams, j, position_sigma, velocity_sigma, north, east, down, vn, ve, vd):
    return position(streams[j], position_sigma, velocity_sigma, north, east, down, vn, ve, vd, ALL)


@kernel
def supply_of(streams, j, sigma, volts):
    return supply_V(streams[j], sigma, volts, True)


__all__ = ["ALL", "attitude", "attitude_of", "imu", "imu_of", "position", "position_of", "pressure_hPa", "pressure_of",
           "supply_V", "supply_of", "vector", "vector_of"]
