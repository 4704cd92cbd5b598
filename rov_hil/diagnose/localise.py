"""Where the model and the flight disagree: degrees of freedom x regimes, and time windows.

Residuals are in units of each channel's noise. Horizontal position errors are turned into
along-track (surge) and cross-track (sway) errors with the measured heading, so every row of
the map is one degree of freedom. A regime is read from the relay states at each sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rov_hil.diagnose.data import FlightData
from rov_hil.diagnose.segments import SegmentSet

DOFS = ("surge", "sway", "heave", "roll", "pitch", "yaw")
REGIMES = ("thrusters off", "forward", "reverse", "turning", "diving", "surfacing", "shallow", "mid", "deep")
DEPTH_REGIMES = ("shallow", "mid", "deep")  # thirds of the flight's depth range
_DOF_CHANNELS = {
    "surge": ("u_m_s", "along_track_m"),
    "sway": ("v_m_s", "cross_track_m"),
    "heave": ("depth_m", "w_m_s"),
    "roll": ("roll_rad", "p_rad_s"),
    "pitch": ("pitch_rad", "q_rad_s"),
    "yaw": ("yaw_rad", "r_rad_s"),
}


def regimes_at(data: FlightData, t_s: np.ndarray) -> dict[str, np.ndarray]:
    """Boolean masks of each regime at the given times (they may overlap)."""
    if len(data.servo_t_s) == 0:
        lv = np.zeros((len(t_s), 3))
    else:
        idx = np.clip(np.searchsorted(data.servo_t_s, t_s, side="right") - 1, 0, None)
        lv = data.servo_levels[idx]
    port, stbd, vert = lv[:, 0], lv[:, 1], lv[:, 2]
    depth = {name: np.zeros(len(t_s), dtype=bool) for name in DEPTH_REGIMES}
    ch = data.channels.get("depth_m")
    if ch is not None and len(ch.values):
        lo, hi = float(np.min(ch.values)), float(np.max(ch.values))
        d = np.interp(t_s, ch.t_s, ch.values)
        edges = (lo + (hi - lo) / 3.0, lo + 2.0 * (hi - lo) / 3.0)
        depth = {"shallow": d < edges[0], "mid": (d >= edges[0]) & (d < edges[1]), "deep": d >= edges[1]}
    return depth | {
        "thrusters off": (port == 0) & (stbd == 0) & (vert == 0),
        "forward": (port > 0) & (stbd > 0),
        "reverse": (port < 0) & (stbd < 0),
        "turning": port != stbd,
        "diving": vert > 0,
        "surfacing": vert < 0,
    }


@dataclass
class Localisation:
    """The gap mapped onto degrees of freedom, regimes, channels and time windows."""

    dof_by_regime: dict[str, dict[str, float | None]]  # RMS in noise units; None: no samples
    dof_total: dict[str, float | None]
    regime_share: dict[str, float]  # fraction of compared time in each regime
    channels: dict[str, float]  # normalised RMSE per channel, largest first
    windows: list[dict]  # worst segments: t0_s, t1_s, total, channel
    segment_t0_s: np.ndarray
    segment_total: np.ndarray

    def as_json(self) -> dict:
        rnd = lambda v: None if v is None else round(float(v), 3)  # noqa: E731
        return {
            "units": "RMS of model minus measurement, in units of each channel's sensor noise (1 = noise floor)",
            "dof_by_regime": {d: {r: rnd(v) for r, v in row.items()} for d, row in self.dof_by_regime.items()},
            "dofs": {d: rnd(v) for d, v in self.dof_total.items()},
            "regime_share": {r: round(v, 3) for r, v in self.regime_share.items()},
            "channels": {c: rnd(v) for c, v in self.channels.items()},
            "windows": self.windows,
        }


def _samples(data: FlightData, sets: list[tuple[SegmentSet, dict[str, np.ndarray]]]):
    """Per channel: times, normalised residuals, global segment numbers (all sets joined)."""
    out: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    for sset, raw in sets:
        for name, res in raw.items():
            sm = sset.samples[name]
            z = res / data.channels[name].noise
            seg = sset.index[sm.seg]
            prev = out.get(name)
            vals = (sm.t_s, z, seg)
            out[name] = vals if prev is None else tuple(np.concatenate([a, b]) for a, b in zip(prev, vals))
    if "north_m" in out and "east_m" in out and "yaw_rad" in data.channels:
        t, zn, seg = out["north_m"]
        _, ze, _ = out["east_m"]
        yaw = np.interp(t, data.channels["yaw_rad"].t_s, np.unwrap(data.channels["yaw_rad"].values))
        c, s = np.cos(yaw), np.sin(yaw)
        out["along_track_m"] = (t, c * zn + s * ze, seg)
        out["cross_track_m"] = (t, -s * zn + c * ze, seg)
    return out


def localise(data: FlightData, sets: list[tuple[SegmentSet, dict[str, np.ndarray]]],
             segment_t0_s: np.ndarray, segment_s: float) -> Localisation:
    """Map residuals of one model (over any segment sets) onto DOFs, regimes and windows."""
    samples = _samples(data, sets)
    masks = {name: regimes_at(data, t) for name, (t, _, _) in samples.items()}
    table: dict[str, dict[str, float | None]] = {}
    dof_total: dict[str, float | None] = {}
    for dof, names in _DOF_CHANNELS.items():
        names = [n for n in names if n in samples]
        row: dict[str, float | None] = {}
        for regime in REGIMES:
            parts = [samples[n][1][masks[n][regime]] for n in names]
            parts = [p for p in parts if len(p)]
            row[regime] = float(np.sqrt(np.mean([np.mean(p * p) for p in parts]))) if parts else None
        table[dof] = row
        allz = [samples[n][1] for n in names if len(samples[n][1])]
        dof_total[dof] = float(np.sqrt(np.mean([np.mean(z * z) for z in allz]))) if allz else None
    ref = "yaw_rad" if "yaw_rad" in masks else next(iter(masks), None)
    share = {r: float(np.mean(masks[ref][r])) if ref else 0.0 for r in REGIMES}
    real = [n for n in samples if n in data.channels]
    chan = {n: float(np.sqrt(np.mean(samples[n][1] ** 2))) for n in real if len(samples[n][1])}
    chan = dict(sorted(chan.items(), key=lambda kv: -kv[1]))

    nseg = len(segment_t0_s)
    per = np.zeros((nseg, len(real)))
    for j, n in enumerate(real):
        _, z, seg = samples[n]
        ss = np.bincount(seg, weights=z * z, minlength=nseg)
        cnt = np.bincount(seg, minlength=nseg)
        per[:, j] = np.where(cnt > 0, ss / np.maximum(cnt, 1), np.nan)
    with np.errstate(invalid="ignore"):
        seg_total = np.sqrt(np.nanmean(per, axis=1)) if len(real) else np.zeros(nseg)
    windows = []
    for i in np.argsort(-np.nan_to_num(seg_total, nan=-1.0))[:5]:
        if not np.isfinite(seg_total[i]):
            continue
        j = int(np.nanargmax(per[i]))
        windows.append({"t0_s": round(float(segment_t0_s[i]), 2), "t1_s": round(float(segment_t0_s[i] + segment_s), 2),
                        "total": round(float(seg_total[i]), 3), "channel": real[j]})
    return Localisation(table, dof_total, share, chan, windows, np.asarray(segment_t0_s), seg_total)
