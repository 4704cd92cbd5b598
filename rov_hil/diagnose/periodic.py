"""A periodic term for the catalogue: a swell's period from the residual's spectrum, its
depth decay from the fit, and its columns for the sparse regression.

A surface swell pushes the vehicle up and down at one period, less the deeper it is. The
residual force of a DOF (rov_hil.diagnose.terms) is scanned for a period (least squares of
sin and cos at each trial frequency, the training windows only: a periodogram that copes with
the segments' uneven windows), the peak refined on a grid fine enough that its phase holds
over the whole flight, and the depth decay L chosen among a range of lengths (no decay
included) by the held-out windows. The columns sin(2 pi t / T) x exp(-depth / L) and
cos(...) then join the catalogue's terms with (T, L) as the [effects.extra_force.swell]
settings; the regression and the replay decide whether they are needed.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from rov_hil.diagnose.terms import ResidualForces
from rov_hil.model.force_terms import SWELL_TERMS

PERIODS_S = (1.5, 30.0)  # the swells a pool or a harbour sees
DECAYS_M = (*np.geomspace(0.15, 20.0, 45), 1e3)  # every 12%; 1e3 m: no decay over a dive
MIN_PEAK_SHARE = 0.05  # a period must explain this share of a DOF's training residual to be tried
COARSE_CYCLES = 4  # frequency steps per 1/span on the scan; the refinement goes 40 times finer


@dataclass(frozen=True)
class Swell:
    """A period found in one DOF's residual force, with its depth decay and what it explains."""

    dof: str
    period_s: float
    decay_m: float
    share: float  # of that DOF's training residual's mean square, at the period (no decay)

    @property
    def settings(self) -> dict[str, float]:
        return {"swell.period_s": self.period_s, "swell.decay_m": self.decay_m}


def _explained(y: np.ndarray, t: np.ndarray, freqs: np.ndarray) -> np.ndarray:
    """Share of y's mean square (y centred) that a sin and cos at each frequency explain."""
    y = y - y.mean()
    total = float(y @ y)
    out = np.zeros(len(freqs))
    if total <= 0:
        return out
    for i0 in range(0, len(freqs), 256):
        w = 2 * np.pi * freqs[i0 : i0 + 256][:, None] * t[None, :]
        s, c = np.sin(w), np.cos(w)
        s -= s.mean(axis=1, keepdims=True)
        c -= c.mean(axis=1, keepdims=True)
        ss, cc, sc = (s * s).sum(1), (c * c).sum(1), (s * c).sum(1)
        ys, yc = s @ y, c @ y
        det = np.maximum(ss * cc - sc * sc, 1e-12)
        out[i0 : i0 + 256] = (cc * ys * ys - 2 * sc * ys * yc + ss * yc * yc) / det / total
    return out


def find_swell(rf: ResidualForces) -> Swell | None:
    """The strongest period over the measured DOFs' training windows, refined, with its
    decay; None when none explains MIN_PEAK_SHARE of a DOF's residual."""
    train = ~rf.held_out
    t = rf.t_s[train]
    if len(t) < 20:
        return None
    span = float(t.max() - t.min())
    lo, hi = 1.0 / PERIODS_S[1], 1.0 / PERIODS_S[0]
    coarse = np.arange(lo, hi, 1.0 / (COARSE_CYCLES * span))
    best = None
    for dof in rf.dofs:
        share = _explained(rf.force[dof][train], t, coarse)
        i = int(np.argmax(share))
        fine = np.linspace(coarse[max(i - 1, 0)], coarse[min(i + 1, len(coarse) - 1)], 81)
        fshare = _explained(rf.force[dof][train], t, fine)
        j = int(np.argmax(fshare))
        if best is None or fshare[j] > best[2]:
            best = (dof, float(fine[j]), float(fshare[j]))
    if best is None or best[2] < MIN_PEAK_SHARE:
        return None
    dof, f, share = best
    return Swell(dof, 1.0 / f, _decay(rf, dof, 1.0 / f), share)


def _decay(rf: ResidualForces, dof: str, period_s: float) -> float:
    """The decay depth whose columns predict the held-out windows of `dof` best."""
    y = rf.force[dof]
    train, test = ~rf.held_out, rf.held_out
    phase = 2 * np.pi * rf.grid_time_s / period_s
    best, low = DECAYS_M[-1], np.inf
    for L in DECAYS_M:
        fade = np.exp(-np.maximum(rf.grid_depth_m, 0.0) / L)
        X = np.stack([rf.window_means(np.sin(phase) * fade), rf.window_means(np.cos(phase) * fade),
                      np.ones(len(y))], axis=1)
        coef = np.linalg.lstsq(X[train], y[train], rcond=None)[0]
        mse = float(np.mean((y[test] - X[test] @ coef) ** 2))
        if mse < low:
            best, low = L, mse
    return best


def with_swell(rf: ResidualForces, swell: Swell) -> ResidualForces:
    """The residual forces with the swell's columns among the windows' terms (usable) and
    its settings."""
    theta, usable = rf.theta.copy(), rf.usable.copy()
    phase = 2 * np.pi * rf.grid_time_s / swell.period_s
    fade = np.exp(-np.maximum(rf.grid_depth_m, 0.0) / swell.decay_m)
    for j, wave in zip(SWELL_TERMS, (np.sin(phase), np.cos(phase))):
        theta[:, j] = rf.window_means(wave * fade)
        usable[j] = True
    return dataclasses.replace(rf, theta=theta, usable=usable, settings=dict(swell.settings))


__all__ = ["Swell", "find_swell", "with_swell"]
