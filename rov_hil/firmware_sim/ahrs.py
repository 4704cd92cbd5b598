"""Attitude from raw IMU samples, as the board computes it when it has only sensors (HIL).

A complementary filter: gyro rates integrated through the Euler kinematics, pulled towards
roll/pitch from the accelerometer (gravity) and yaw from the tilt-compensated magnetometer
with time constant `tau_s`. Good enough for a pilot's attitude display and for closing the
hardware-in-the-loop test; not a navigation-grade estimator.
"""

from __future__ import annotations

import math

from rov_hil.sim.sensors import EARTH_FIELD_NED_GAUSS


def wrap_pi(a: float) -> float:
    """Wrap an angle to [-pi, pi) (scalar; the model's wrap_pi is for arrays)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def tilt_from_accel(f: tuple[float, float, float]) -> tuple[float, float]:
    """Roll and pitch from specific force in body axes (at rest f = -g in body axes)."""
    fx, fy, fz = f
    return math.atan2(-fy, -fz), math.atan2(fx, math.hypot(fy, fz))


def yaw_from_mag(m: tuple[float, float, float], roll: float, pitch: float,
                 field_ned=EARTH_FIELD_NED_GAUSS) -> float:
    """Heading from the magnetometer, tilt-compensated, corrected for the local declination."""
    mx, my, mz = m
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    # Undo roll then pitch: level-frame components of the measured field.
    y1 = cr * my - sr * mz
    z2 = sr * my + cr * mz
    x1 = cp * mx + sp * z2
    declination = math.atan2(field_ned[1], field_ned[0])
    return wrap_pi(math.atan2(-y1, x1) + declination)


class ComplementaryAhrs:
    def __init__(self, tau_s: float = 0.5) -> None:
        self.tau_s = tau_s
        self.roll = self.pitch = self.yaw = 0.0
        self.rates = (0.0, 0.0, 0.0)
        self.initialised = False

    def update(self, dt_s: float, acc, gyro, mag) -> tuple[float, float, float]:
        roll_a, pitch_a = tilt_from_accel(acc)
        yaw_m = yaw_from_mag(mag, roll_a if not self.initialised else self.roll,
                             pitch_a if not self.initialised else self.pitch)
        self.rates = tuple(gyro)
        if not self.initialised:
            self.roll, self.pitch, self.yaw = roll_a, pitch_a, yaw_m
            self.initialised = True
            return self.roll, self.pitch, self.yaw
        p, q, r = gyro
        sr, cr = math.sin(self.roll), math.cos(self.roll)
        cp = max(math.cos(self.pitch), 1e-3)
        tp = math.sin(self.pitch) / cp
        roll = self.roll + dt_s * (p + (q * sr + r * cr) * tp)
        pitch = self.pitch + dt_s * (q * cr - r * sr)
        yaw = self.yaw + dt_s * (q * sr + r * cr) / cp
        k = min(1.0, dt_s / self.tau_s) if self.tau_s > 0 else 1.0
        self.roll = wrap_pi(roll + k * wrap_pi(roll_a - roll))
        self.pitch = pitch + k * (pitch_a - pitch)
        self.yaw = wrap_pi(yaw + k * wrap_pi(yaw_m - yaw))
        return self.roll, self.pitch, self.yaw
