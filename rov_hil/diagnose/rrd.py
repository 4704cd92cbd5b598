"""The diagnosis's tracks for its .rrd: measured, nominal and augmented, channel by channel.

The model tracks are the segment replays (re-started from the measured state), so they break
at segment boundaries; with external positioning, the tracks are also given in 3D (NED). The
Rerun calls themselves are rov_hil.recording.diagnosis's: this module only shapes the data.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rov_hil.diagnose.workflow import Diagnosis
from rov_hil.recording.diagnosis import DiagnosisTracks, write_diagnosis_rrd


def _series(d: Diagnosis, name: str):
    """(t, values) of the measured channel and of both model tracks (NaN between segments)."""
    ch = d.data.channels[name]
    y = np.unwrap(ch.values) if name == "yaw_rad" else ch.values
    tracks = {"measured": (ch.t_s, y)}
    aug_train = d.after_train if d.after_train is not None else d.nominal_train
    aug_test = d.after_test if d.after_test is not None else d.nominal_test
    for label, parts in (("nominal", (d.nominal_train, d.nominal_test)), ("augmented", (aug_train, aug_test))):
        ts, vs = [], []
        for sset, rep in zip((d.ctx.train, d.ctx.test), parts):
            if name not in rep.raw:
                continue
            sm = sset.samples[name]
            meas = np.interp(sm.t_s, ch.t_s, y)
            vals = meas + rep.raw[name]
            # A gap sample after each segment, so the line breaks where the model restarts.
            last = np.r_[sm.seg[1:] != sm.seg[:-1], True]
            ts.append(sm.t_s)
            vs.append(vals)
            ts.append(sm.t_s[last] + 1e-3)
            vs.append(np.full(int(last.sum()), np.nan))
        if ts:
            t, v = np.concatenate(ts), np.concatenate(vs)
            order = np.argsort(t, kind="stable")
            tracks[label] = (t[order], v[order])
    return tracks


def _strips(points: np.ndarray) -> list[np.ndarray]:
    """The runs of finite rows of an (n, 3) array: the line breaks where a segment restarts."""
    strips, cur = [], []
    for p in points:
        if np.all(np.isfinite(p)):
            cur.append(p)
        elif cur:
            strips.append(np.array(cur))
            cur = []
    if cur:
        strips.append(np.array(cur))
    return strips


def tracks(d: Diagnosis) -> DiagnosisTracks:
    """Every compared channel's three tracks, and the 3D tracks when the flight had positioning."""
    channels = {name: _series(d, name) for name in sorted(d.data.channels)}
    world: dict[str, list[np.ndarray]] = {}
    if d.data.has_position:
        north, east = channels["north_m"], channels["east_m"]
        depth = channels.get("depth_m")
        for label in ("measured", "nominal", "augmented"):
            if label not in north or label not in east:
                continue
            tn, n = north[label]
            te, e = east[label]
            z = np.interp(tn, *depth["measured"]) if depth is not None else np.zeros_like(n)
            if depth is not None and label in depth:
                tz, dz = depth[label]
                z = np.interp(tn, tz[np.isfinite(dz)], dz[np.isfinite(dz)])
            world[label] = _strips(np.stack([n, np.interp(tn, te, e), z], axis=1))
    verdict = (f"effect: {' + '.join(d.effects) or d.decision.effect}\n{d.decision.reason}\n"
               f"held-out gap {d.gap_before.total:.2f} -> {d.gap_after.total:.2f} x noise")
    return DiagnosisTracks(recording_id=f"diagnose-{Path(d.source).stem}", verdict=verdict,
                           channels=channels, world=world)


def write_rrd(d: Diagnosis, path: str | Path) -> Path:
    """Save the three tracks of every compared channel (and 3D positions) to a .rrd file."""
    return write_diagnosis_rrd(tracks(d), path)
