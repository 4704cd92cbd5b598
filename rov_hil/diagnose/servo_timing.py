"""A coarse actuator record: where between two SERVO_OUTPUT_RAW records a relay changed.

The replay needs each relay change to within a fraction of a millisecond: a thruster that
switches on turns the vehicle at several rad/s^2, so a change placed 10 ms off puts ten times
the gyro's noise into the yaw rate. Firmwares that send SERVO_OUTPUT_RAW at every change
(this project's) give the instant; some stream it at a few Hz only, and a change is then
known only to lie between two records. The measured rates show it: at a change the DOFs'
accelerations jump by what the thrust law predicts (the allocation over the inertia), a kink
in the measured velocities. Each change is placed where a kink of that pattern (its size
scaled by one free factor: the thrust may be off) over a quadratic background fits the
measured velocities best, between its two records. A change that no kink shows cannot be
placed; when some cannot, the flight is refused in one line naming the stream's rate and
the rate the replay would need.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rov_hil.model.dynamics import plant_params
from rov_hil.model.thrusters import allocation_matrix, thrust_law
from rov_hil.model.vehicle import Vehicle

# body velocity channel of each DOF (the ones a flight may measure)
VELOCITY = ("u_m_s", "v_m_s", "w_m_s", "p_rad_s", "q_rad_s", "r_rad_s")
GRID_S = 0.001  # trial instants of a change
WINDOW_S = 0.6  # measured velocities this far either side of the interval
MIN_KINK = 25.0  # the kink must lower the noise-weighted squared error by this (5 sigma)
MAX_UNPLACED = 0.05  # share of changes that may stay unplaced (put at their interval's middle)
ON_CHANGE_OFF_GRID = 0.5  # share of change records off the stream's periodic grid: sent at changes
GAP_S = 0.5  # a longer silence of SERVO_OUTPUT_RAW is a gap: the valid spans leave it out (data.py)
LINK_RATE_HZ = 50.0  # ROV-LINK.md's SERVO_OUTPUT_RAW rate (and a record at every change besides)
EXACT_S = 0.003  # placed this close to their records, the records were the instants


@dataclass(frozen=True)
class ServoStream:
    """How the actuator record places the relays' changes, and what the replay needs."""

    rate_hz: float
    on_change: bool  # a record at every change: the instants are known
    needed_s: float  # how close to its instant a change must be placed
    changes: int = 0
    placed: int = 0  # changes placed from the measured velocities (a periodic stream)
    median_fit_s: float = 0.0  # their fits' median spread of the instant (one sigma)

    @property
    def needed_hz(self) -> float:
        return 1.0 / self.needed_s

    def words(self) -> str:
        if self.on_change:
            return ""
        return (f"SERVO_OUTPUT_RAW at {self.rate_hz:.3g} Hz with no record at the relays' changes: "
                f"{self.placed} of {self.changes} changes placed from the measured velocities between records "
                f"(median uncertainty {1000 * self.median_fit_s:.1f} ms)")

    def refusal(self, source: str) -> str:
        return (f"{source}: SERVO_OUTPUT_RAW comes at {self.rate_hz:.3g} Hz with no record at the relays' changes, "
                f"and {self.changes - self.placed} of {self.changes} changes cannot be placed from the measured "
                f"velocities: the replay needs each change to within {1000 * self.needed_s:.2g} ms (SERVO_OUTPUT_RAW "
                f"at every change, or at {self.needed_hz:.0f} Hz)")

    @property
    def usable(self) -> bool:
        return self.on_change or self.changes - self.placed <= MAX_UNPLACED * max(self.changes, 1)


def _changes(levels: np.ndarray) -> np.ndarray:
    return np.nonzero(np.any(levels[1:] != levels[:-1], axis=1))[0] + 1


def _kick(vehicle: Vehicle, old, new, supply_V: float) -> np.ndarray:
    """(6,) the jump of each DOF's acceleration when the relays go from old to new levels."""
    law = thrust_law(vehicle)
    dT = np.array(law.thrust_N([c * supply_V for c in new])) - np.array(law.thrust_N([c * supply_V for c in old]))
    p = plant_params(vehicle)
    inertia = np.array([p.m1, p.m2, p.m3, p.j4, p.j5, p.j6])
    return (allocation_matrix(vehicle) @ dT) / inertia


def needed_s(vehicle: Vehicle, noise: dict[str, float], supply_V: float) -> float:
    """The timing error that puts one noise sigma into the most sensitive measured velocity
    at a full thrust change of one thruster."""
    worst = np.inf
    n = len(vehicle.thrusters)
    for k in range(n):
        on = [0] * n
        on[k] = 1
        kick = np.abs(_kick(vehicle, [0] * n, on, supply_V))
        for dof, name in enumerate(VELOCITY):
            if name in noise and kick[dof] > 0:
                worst = min(worst, noise[name] / kick[dof])
    return float(worst) if np.isfinite(worst) else 0.02


def on_change(t_s: np.ndarray, levels: np.ndarray) -> tuple[bool, float]:
    """Whether the stream carries a record at each change (change records off its periodic
    grid), and its periodic rate."""
    if len(t_s) < 3:
        return True, 0.0
    period = float(np.median(np.diff(t_s)))
    idx = _changes(levels)
    if period <= 0 or len(idx) == 0:
        return True, 1.0 / period if period > 0 else 0.0
    before = np.diff(t_s)[idx - 1]
    if 1.0 / period >= LINK_RATE_HZ * (1.0 - 1e-3) and np.all((before <= 1.5 * period) | (before > GAP_S)):
        # ROV-LINK.md's stream: 50 Hz, and at once at every relay change. A change on a tick
        # (a programme run on the board's 50 Hz loop) is its own record, unless the record
        # before it was lost (the change may then have come in the lost one's place); after
        # a gap the valid spans start again past it.
        return True, 1.0 / period
    phase = (t_s - t_s[0]) / period
    off = np.abs(phase - np.round(phase)) * period
    return bool(np.mean(off[idx] > max(0.002, 0.05 * period)) >= ON_CHANGE_OFF_GRID), 1.0 / period


def after_lost(t_s: np.ndarray, levels: np.ndarray) -> np.ndarray:
    """Per change of a stream with a record at every change: whether a record was lost just
    before it (a longer step than the stream's period, shorter than a gap). The change may
    have been in the lost record, so it is known only to lie between the two records kept."""
    idx = _changes(levels)
    if len(t_s) < 3 or len(idx) == 0:
        return np.zeros(len(idx), dtype=bool)
    period = float(np.median(np.diff(t_s)))
    before = np.diff(t_s)[idx - 1]
    return (before > 1.5 * period) & (before <= GAP_S)


def records_were_exact(t_s: np.ndarray, placed: np.ndarray, levels: np.ndarray, located: np.ndarray) -> bool:
    """Whether the changes the rates placed (`located`, per change) sit at their records
    (within EXACT_S, most of them): a stream on its grid whose relays changed on its ticks."""
    idx = _changes(levels)[located]
    return len(idx) > 0 and float(np.mean(np.abs(placed[idx] - t_s[idx]) <= EXACT_S)) >= 0.8


def place_changes(t_s: np.ndarray, levels: np.ndarray, channels: dict, vehicle: Vehicle, supply_V: float,
                  delay_s: float, accel: dict | None = None,
                  only: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, list[float]]:
    """The records' times with each change moved to where the measured velocities kink
    and the accelerometers step (commanded: less the switch delay); which changes were
    placed (a change that shows in nothing stays at its interval's middle), and the placed
    ones' fits' spreads. `channels`: name -> data.Channel of the measured velocities;
    `accel`: axis (0, 1, 2) -> (t_s, specific force, noise) of SCALED_IMU, if logged;
    `only` (per change): the changes to place, the others kept at their records."""
    idx = _changes(levels)
    out = np.array(t_s, dtype=float)
    names = [n for n in VELOCITY if n in channels]
    located, spreads = np.zeros(len(idx), dtype=bool), []
    previous = -np.inf
    for m, i in enumerate(idx):
        a, b = float(t_s[i - 1]), float(t_s[i])
        if only is not None and not only[m]:
            previous = b + delay_s
            continue
        following = float(t_s[idx[m + 1] - 1]) if m + 1 < len(idx) else b + WINDOW_S
        lo, hi = max(a - WINDOW_S, previous + 0.02), min(b + WINDOW_S, following + delay_s)
        kick = _kick(vehicle, levels[i - 1], levels[i], supply_V)
        pieces = []
        for name in names:
            ch = channels[name]
            dof = VELOCITY.index(name)
            sel = np.nonzero((ch.t_s >= lo) & (ch.t_s <= hi))[0]
            if kick[dof] == 0 or len(sel) < 6:
                continue
            t, y = ch.t_s[sel], ch.values[sel]
            h = np.diff(t)
            ok = h <= 3.0 * np.median(h)  # a lost sample's long difference is left out
            scale = 1.0 / (np.sqrt(2.0) * ch.noise)
            pieces.append((t[:-1][ok], t[1:][ok], np.diff(y)[ok] * scale, 0.5 * (y[1:] + y[:-1])[ok], h[ok],
                           kick[dof] * scale))
        for axis, (ta, fa, noise) in (accel or {}).items():
            sel = (ta >= lo) & (ta <= hi)
            if kick[axis] != 0 and sel.sum() >= 6:
                # A step in the specific force: a zero-length "difference" at each sample.
                t = ta[sel]
                pieces.append((t, t, fa[sel] / noise, None, None, kick[axis] / noise))
        if not pieces:
            out[i] = 0.5 * (a + b)
            continue
        best = _kink(pieces, np.arange(a + delay_s, b + delay_s + 1e-9, GRID_S))
        if best is None:
            out[i] = 0.5 * (a + b)
            continue
        tau, spread = best
        out[i] = min(max(tau - delay_s, a + 1e-6), b)
        previous = tau
        located[m] = True
        spreads.append(spread)
    return out, located, spreads


def _kink(pieces: list, taus: np.ndarray) -> tuple[float, float] | None:
    """The instant of the best kink of the predicted pattern, with the spread of its fit;
    None without a clear one. Each piece is one channel's differences between consecutive
    samples (start, end, difference, mean value, step, kick: weighted by the noise): a
    difference is the step times the background acceleration, c0 + c1 v + c2 v|v| (the
    DOF's own damping, fitted per channel, projected out), plus the kick times the part of
    the step after the instant."""
    n = sum(len(p[2]) for p in pieces)
    B = np.zeros((n, 3 * len(pieces)))
    d = np.zeros(n)
    kicks = np.zeros((n, len(taus)))
    row = 0
    centre = 0.5 * (taus[0] + taus[-1])
    for c, (t0, t1, diff, v, h, kick) in enumerate(pieces):
        rows = slice(row, row + len(diff))
        # (a channel's own scale does not matter: its background's coefficients are free)
        if v is None:  # an accelerometer's samples: a step over a quadratic background in time
            x = t0 - centre
            B[rows, 3 * c:3 * c + 3] = np.stack([np.ones_like(x), x, x * x], axis=1)
            kicks[rows] = kick * (t0[:, None] >= taus[None, :])
        else:
            B[rows, 3 * c:3 * c + 3] = np.stack([h, h * v, h * v * np.abs(v)], axis=1)
            kicks[rows] = kick * np.clip(t1[:, None] - np.maximum(taus[None, :], t0[:, None]), 0.0, None)
        d[rows] = diff
        row += len(diff)
    Q, _ = np.linalg.qr(B)
    dr = d - Q @ (Q.T @ d)
    kr = kicks - Q @ (Q.T @ kicks)
    num = dr @ kr
    den = np.einsum("nt,nt->t", kr, kr)
    gain = np.where(den > 0, num * num / np.maximum(den, 1e-12), 0.0)
    scale = np.where(den > 0, num / np.maximum(den, 1e-12), 0.0)
    gain = np.where(scale > 0.3, gain, 0.0)  # the kink's sign and rough size, as the thrust law says
    j = int(np.argmax(gain))
    if gain[j] < MIN_KINK:
        return None
    # The instant's spread: where the gain falls by one (a chi-square of one degree of freedom).
    within = taus[gain >= gain[j] - 1.0]
    return float(taus[j]), float(0.5 * (within.max() - within.min()) + 0.5 * GRID_S)


__all__ = ["ServoStream", "after_lost", "needed_s", "on_change", "place_changes", "records_were_exact"]
