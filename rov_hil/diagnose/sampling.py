"""The model at the measured samples: replayed states interpolated to each sample's instant
and turned into the fits' residual rows (model minus measurement, angles wrapped).

segments.simulate replays every segment of a set under every variant on the replay's step
grid; the sensors sampled in between. Channels sampled at the same instants (one MAVLink
message's fields) are interpolated in one pass.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rov_hil.core.attitude import euler_from_quaternion, wrap_pi
from rov_hil.diagnose.segments import RATE_CHANNELS, SegmentSet
from rov_hil.model import batch_kernel

# Where each compared channel lives in the 13-state (angles are computed from the quaternion).
STATE_INDEX = {"north_m": 0, "east_m": 1, "depth_m": 2, "u_m_s": 7, "v_m_s": 8, "w_m_s": 9,
               "p_rad_s": 10, "q_rad_s": 11, "r_rad_s": 12}


def residual_rows(traj: np.ndarray, sset: SegmentSet, bias: np.ndarray,
                  layout: Sequence[tuple[str, slice]], n: int) -> np.ndarray:
    """Model minus measurement at every sample, (K, n): channel `name` in columns `slice` of
    the layout (the fit's stacked rows), angles wrapped to [-pi, pi).

    The model's value at a sample is linear interpolation between steps, compiled where numba
    is installed (numpy's gathers were a third of a replay's cost), else on numpy
    (_sample_numpy: the same formula; tests hold the two equal), one pass for all channels
    sampled at the same instants (ATTITUDE's angles and rates). The Euler angles stay on
    numpy, whose vectorised atan2 beats a compiled loop. Written straight into the rows: one
    array for every fit a batch serves, not a dictionary of channels copied into each fit's."""
    sample = batch_kernel.sampler() or _sample_numpy
    traj = np.ascontiguousarray(traj, dtype=float)
    K, S = bias.shape[0], sset.n
    out = np.empty((K, n))
    where = dict(layout)
    for group in _sample_groups(sset, tuple(where)):
        seg, step, frac = group.where
        values = sample(traj, group.state_rows, S, seg, step, frac, K, np.empty((len(group.state_rows), K, len(seg))))
        angles = None
        for name in group.names:
            sm, sl = sset.samples[name], where[name]
            if name in STATE_INDEX:
                val = values[group.state_rows_of[name]]
                if name in RATE_CHANNELS:
                    val += bias[:, RATE_CHANNELS.index(name)][:, None]
                np.subtract(val, sm.y[None, :], out=out[:, sl])
                continue
            if angles is None:
                q = values[group.quaternion:group.quaternion + 4]
                angles = dict(zip(("roll_rad", "pitch_rad", "yaw_rad"), euler_from_quaternion(q[0], q[1], q[2], q[3])))
            out[:, sl] = wrap_pi(angles[name] - sm.y[None, :])
    return out


@dataclass(frozen=True)
class _SampleGroup:
    """Channels sampled at the same instants of a segment set: one interpolation pass."""

    names: tuple[str, ...]
    where: tuple[np.ndarray, np.ndarray, np.ndarray]  # seg, step, frac (int64, int64, float)
    state_rows: np.ndarray  # the state rows to interpolate (int64)
    state_rows_of: dict[str, int]  # state channel -> its row of the interpolated values
    quaternion: int  # where the quaternion's four rows start, -1 without an angle channel


def _sample_groups(sset: SegmentSet, names: tuple[str, ...]) -> list[_SampleGroup]:
    key = ("sample_groups", names)
    if key in sset.cache:
        return sset.cache[key]
    groups: list[list[str]] = []
    for name in names:
        home = next((g for g in groups if _same_times(sset, g[0], name)), None)
        if home is None:
            groups.append([name])
        else:
            home.append(name)
    out = []
    for g in groups:
        sm = sset.samples[g[0]]
        rows = [STATE_INDEX[c] for c in g if c in STATE_INDEX]
        quaternion = -1
        if any(c not in STATE_INDEX for c in g):
            quaternion = len(rows)
            rows += list(_QUATERNION_ROWS)
        out.append(_SampleGroup(tuple(g), (np.ascontiguousarray(sm.seg, dtype=np.int64),
                                           np.ascontiguousarray(sm.step, dtype=np.int64),
                                           np.ascontiguousarray(sm.frac, dtype=float)),
                                np.array(rows, dtype=np.int64),
                                {c: i for i, c in enumerate(c for c in g if c in STATE_INDEX)}, quaternion))
    sset.cache[key] = out
    return out


_QUATERNION_ROWS = np.arange(3, 7, dtype=np.int64)


def _sample_numpy(traj, rows, S, seg, step, frac, K, out):
    """State rows `rows` between steps at each sample, for K variants of S segments:
    out[r, k, m] from column k * S + seg[m] (rov_hil.model._compiled.sample_states on numpy)."""
    cols = (np.arange(K) * S)[:, None] + seg[None, :]
    i0 = step[None, :]
    i1 = np.minimum(i0 + 1, traj.shape[0] - 1)
    f = frac[None, :]
    for r, j in enumerate(rows):
        out[r] = traj[i0, j, cols] * (1.0 - f) + traj[i1, j, cols] * f
    return out


def _same_times(sset: SegmentSet, a: str, b: str) -> bool:
    """Whether two channels are sampled at the same places of the replay (asked only while
    _sample_groups builds its cached groups)."""
    x, y = sset.samples[a], sset.samples[b]
    return np.array_equal(x.seg, y.seg) and np.array_equal(x.step, y.step) and np.array_equal(x.frac, y.frac)


__all__ = ["STATE_INDEX", "residual_rows"]
