"""The diagnosis as a Rerun recording: measured, nominal and augmented tracks of every channel.

All Rerun calls of the diagnosis live here. Each channel is one plot (`channels/NAME`) with
three series; the model tracks are the segment replays (re-started from the measured state),
so they break at segment boundaries. With external positioning, the tracks are also drawn in
3D (NED, `world/...`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hil.diagnose.workflow import Diagnosis
from groundstation.recording.rerun_cli import disable_analytics

APPLICATION_ID = "rov_hil_diagnose"
TRACK_COLOURS = {"measured": (90, 90, 90), "nominal": (214, 39, 40), "augmented": (31, 119, 180)}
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


def write_rrd(d: Diagnosis, path: str | Path) -> Path:
    """Save the three tracks of every compared channel (and 3D positions) to a .rrd file."""
    disable_analytics()
    import rerun as rr

    path = Path(path)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=f"diagnose-{Path(d.source).stem}")
    rec.save(str(path))
    rec.log("verdict", rr.TextDocument(f"effect: {' + '.join(d.effects) or d.decision.effect}\n{d.decision.reason}\n"
                                       f"held-out gap {d.gap_before.total:.2f} -> {d.gap_after.total:.2f} x noise"),
            static=True)
    for name in sorted(d.data.channels):
        for label, (t, v) in _series(d, name).items():
            entity = f"channels/{name}/{label}"
            rec.log(entity, rr.SeriesLines(colors=[TRACK_COLOURS[label]], names=[label]), static=True)
            keep = np.isfinite(t)
            rec.send_columns(entity, indexes=[rr.TimeColumn("vehicle_time", duration=t[keep])],
                             columns=rr.Scalars.columns(scalars=v[keep]))
    if d.data.has_position:
        north, east = _series(d, "north_m"), _series(d, "east_m")
        depth = _series(d, "depth_m") if "depth_m" in d.data.channels else None
        for label in ("measured", "nominal", "augmented"):
            if label not in north or label not in east:
                continue
            tn, n = north[label]
            te, e = east[label]
            z = np.interp(tn, *depth["measured"]) if depth is not None else np.zeros_like(n)
            if depth is not None and label in depth:
                tz, dz = depth[label]
                z = np.interp(tn, tz[np.isfinite(dz)], dz[np.isfinite(dz)])
            pts = np.stack([n, np.interp(tn, te, e), z], axis=1)
            strips, cur = [], []
            for p in pts:
                if np.all(np.isfinite(p)):
                    cur.append(p)
                elif cur:
                    strips.append(np.array(cur))
                    cur = []
            if cur:
                strips.append(np.array(cur))
            rec.log(f"world/{label}", rr.LineStrips3D(strips, colors=[TRACK_COLOURS[label]]), static=True)
        rec.log("world", rr.ViewCoordinates.FRD, static=True)
    rec.flush()
    rec.disconnect()
    return path
