"""What the gap follows: each DOF's residual force against the quantities it might depend on.

Beside the DOF-by-regime map, the residual generalised force of each degree of freedom
(rov_hil.diagnose.terms: the force the model misses at the measured states) is set against every
candidate quantity of the catalogue: depth, the body velocities, their squares and products,
sin(roll), sin(pitch), heading, time since the start, supply voltage, each thruster's relay
state. The quantities it follows are those it correlates with most strongly (|r|); the plot
shows the force against the top ones, binned, so a straight line or a parabola shows.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rov_hil.diagnose.terms import ResidualForces
from rov_hil.model.force_terms import TERMS

FOLLOW_R = 0.3  # |r| below this: it follows nothing in particular

# Short words for the quantity a term stands for ("sway: 19x noise, follows roll").
_LABEL = {"depth_m": "depth", "sin_roll": "roll", "sin_pitch": "pitch", "sin_heading": "heading",
          "cos_heading": "heading", "time_s": "time", "supply_sag_V": "supply voltage",
          "u_m_s": "surge speed u", "v_m_s": "sway speed v", "w_m_s": "heave speed w",
          "p_rad_s": "roll rate p", "q_rad_s": "pitch rate q", "r_rad_s": "yaw rate r"}


def label(term: str) -> str:
    """Plain words for what a term follows."""
    if term in _LABEL:
        return _LABEL[term]
    for a in "uvwpqr":  # a |a| and a^2 follow the same speed as a
        if term in (f"{a}_abs_{a}", f"{a}2"):
            return _LABEL[next(k for k in _LABEL if k.startswith(a + "_"))]
    if term.endswith("_x_speed"):
        return f"the {term.split('_')[1]} thruster times its speed"
    if term.startswith("swell_"):
        return "a periodic swell"
    if term.startswith(("relay_", "on_")):
        return f"the {term.split('_', 1)[1]} thruster"
    t = next(t for t in TERMS if t.name == term)
    return t.words


@dataclass(frozen=True)
class Follow:
    term: str
    r: float  # correlation of the residual force with the term over the windows

    @property
    def words(self) -> str:
        return label(self.term)


def follows(rf: ResidualForces, dof: str, top: int = 3) -> list[Follow]:
    """The quantities the DOF's residual force correlates with most, strongest first (one
    per label: u and u|u| are both 'surge speed', the stronger is kept)."""
    y = rf.force[dof]
    y = y - y.mean()
    out: dict[str, Follow] = {}
    sy = float(np.sqrt(np.sum(y * y)))
    if sy == 0:
        return []
    for j, t in enumerate(TERMS):
        if t.name == "constant" or not rf.usable[j]:
            continue
        x = rf.theta[:, j] - rf.theta[:, j].mean()
        sx = float(np.sqrt(np.sum(x * x)))
        if sx == 0:
            continue
        r = float(np.sum(x * y) / (sx * sy))
        key = label(t.name)
        if key not in out or abs(r) > abs(out[key].r):
            out[key] = Follow(t.name, r)
    ranked = sorted(out.values(), key=lambda f: -abs(f.r))
    return ranked[:top]


def follows_words(rf: ResidualForces, dof: str) -> str:
    """'follows roll' / 'follows roll and surge speed u' / 'follows no single quantity'."""
    top = [f for f in follows(rf, dof, 2) if abs(f.r) >= FOLLOW_R]
    if not top:
        return "follows no single quantity"
    return "follows " + " and ".join(f.words for f in top)


def follows_json(rf: ResidualForces) -> dict:
    return {
        "units": "residual generalised force (N, or N m for roll/pitch/yaw) at the measured states; r: correlation",
        "dofs": {d: {"rms": round(rf.rms(d), 5), "follows": [{"quantity": f.term, "words": f.words, "r": round(f.r, 3)}
                                                              for f in follows(rf, d)]} for d in rf.dofs},
    }


def plot_follows(rf: ResidualForces, path: Path, dofs: list[str] | None = None) -> None:
    """The residual force of the worst DOFs against the quantities it follows most (binned)."""
    import matplotlib.pyplot as plt

    if dofs is None:
        # The DOFs whose residual force stands out most from what sensor noise puts into it.
        dofs = sorted(rf.dofs, key=lambda d: -rf.rms(d) / max(rf.floor.get(d, 0.0), 1e-12))[:3]
    dofs = [d for d in dofs if d in rf.force][:3] or list(rf.dofs)[:1]
    fig, axes = plt.subplots(len(dofs), 3, figsize=(12, 3.0 * len(dofs)), squeeze=False)
    for row, dof in zip(axes, dofs):
        fl = follows(rf, dof, 3)
        y = rf.force[dof]
        for ax, f in zip(row, fl):
            x = rf.theta[:, TERMS.index(next(t for t in TERMS if t.name == f.term))]
            ax.plot(x, y, ",", color="0.6")  # pixel markers: thousands of samples (plots.plot_residuals)
            edges = np.unique(np.quantile(x, np.linspace(0, 1, 13)))
            if len(edges) > 2:
                idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2)
                centres = [x[idx == k].mean() for k in range(len(edges) - 1) if np.any(idx == k)]
                means = [y[idx == k].mean() for k in range(len(edges) - 1) if np.any(idx == k)]
                ax.plot(centres, means, "o-", color="tab:red", ms=3)
            ax.set_xlabel(f"{f.term}  (r = {f.r:+.2f})", fontsize=8)
            ax.set_ylabel(f"{dof} residual [{'N' if dof in ('surge', 'sway', 'heave') else 'N m'}]", fontsize=8)
        for ax in row[len(fl):]:
            ax.axis("off")
    fig.suptitle("what the gap follows: residual force of each DOF at the measured states vs candidate quantities "
                 "(red: binned means)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


__all__ = ["FOLLOW_R", "Follow", "follows", "follows_json", "follows_words", "label", "plot_follows"]
