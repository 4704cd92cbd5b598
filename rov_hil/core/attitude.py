"""Attitude conversions (zyx Euler angles are an output; the model's state is a quaternion).

Pure and I/O-free: the model, the firmware, the console and the recorder all use these.
"""

from __future__ import annotations

import math

import numpy as np

from rov_hil.core.jit import jitable


def quaternion_from_euler(roll_rad: float, pitch_rad: float, yaw_rad: float) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z) body->NED for zyx Euler angles."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


@jitable
def yaw_of(qw, qx, qy, qz):
    """The zyx Euler yaw (heading) [rad] of a unit quaternion of floats."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


@jitable
def euler_of(qw, qx, qy, qz):
    """zyx Euler angles (roll, pitch, yaw) [rad] of a unit quaternion of floats."""
    roll = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (qw * qy - qz * qx))))
    return roll, pitch, yaw_of(qw, qx, qy, qz)


def euler_from_quaternion(qw, qx, qy, qz):
    """zyx Euler angles (roll, pitch, yaw) [rad] of a unit quaternion; floats or arrays."""
    if isinstance(qw, float):
        return euler_of(qw, qx, qy, qz)
    roll = np.arctan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    pitch = np.arcsin(np.clip(2.0 * (qw * qy - qz * qx), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return roll, pitch, yaw


def wrap_pi(angle_rad):
    """Wrap an angle (or array) to [-pi, pi).

    Arrays take a fast path: where angle + pi already lies in [0, 2 pi), the remainder is
    that number itself (fmod is exact there), so only the others pay for numpy's slow
    floating remainder, and the result is the same to the last bit."""
    shifted = np.asarray(angle_rad) + np.pi
    if shifted.ndim == 0:
        return shifted % (2.0 * np.pi) - np.pi
    out = shifted - np.pi
    outside = (shifted < 0.0) | (shifted >= 2.0 * np.pi)
    if outside.any():
        out[outside] = shifted[outside] % (2.0 * np.pi) - np.pi
    return out


def quaternion_xyzw(roll_rad, pitch_rad, yaw_rad):
    """Body->NED rotation of zyx Euler angles as (x, y, z, w), Rerun's order.

    Floats give a tuple; arrays of n angles give an (n, 4) array.
    """
    if isinstance(roll_rad, (float, int)):
        w, x, y, z = quaternion_from_euler(float(roll_rad), float(pitch_rad), float(yaw_rad))
        return (x, y, z, w)
    roll, pitch, yaw = (np.asarray(a, dtype=float) for a in (roll_rad, pitch_rad, yaw_rad))
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.column_stack([
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ])


def ned_to_body(north, east, down, roll_rad, pitch_rad, yaw_rad):
    """A NED vector in body axes, R^T v with R = Rz(yaw) Ry(pitch) Rx(roll).

    Floats give a tuple (x, y, z) of floats; arrays of n give a tuple of three arrays.
    """
    lib = math if isinstance(roll_rad, (float, int)) else np
    cr, sr = lib.cos(roll_rad), lib.sin(roll_rad)
    cp, sp = lib.cos(pitch_rad), lib.sin(pitch_rad)
    cy, sy = lib.cos(yaw_rad), lib.sin(yaw_rad)
    x1 = cy * north + sy * east
    y1 = -sy * north + cy * east
    x = cp * x1 - sp * down
    z1 = sp * x1 + cp * down
    return x, cr * y1 + sr * z1, -sr * y1 + cr * z1
