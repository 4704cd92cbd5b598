"""The diagnosis report's PNG plots: measured vs nominal vs augmented tracks, residuals
before and after, the DOF-by-regime map of the gap, the gap per channel, the candidates."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rov_hil.diagnose.gap import unit_of
from rov_hil.diagnose.localise import DOFS, REGIMES
from rov_hil.diagnose.parallel import ForkedMap
from rov_hil.diagnose.select import MIN_IMPROVEMENT
from rov_hil.diagnose.workflow import Diagnosis

PLOTS = ("tracks.png", "residuals.png", "gap_map.png", "gap_by_channel.png", "candidates.png", "follows.png")


def _tracks(d: Diagnosis, name: str):
    """Per segment set: (t, measured, nominal, augmented) of a channel, model = measured + residual."""
    out = []
    aug_train = d.after_train if d.after_train is not None else d.nominal_train
    aug_test = d.after_test if d.after_test is not None else d.nominal_test
    for sset, nom, aug in ((d.ctx.train, d.nominal_train, aug_train), (d.ctx.test, d.nominal_test, aug_test)):
        sm = sset.samples[name]
        if name not in nom.raw:
            continue
        y = sm.y
        if name == "yaw_rad":
            # On the branch of the measured track's unwrap (plot_tracks draws np.unwrap of the
            # whole channel): unwrapping the segments' samples alone started each set on its
            # own branch, and the model tracks sat whole turns away from the measured one.
            ch = d.data.channels[name]
            ref = np.interp(sm.t_s, ch.t_s, np.unwrap(ch.values))
            y = y + 2.0 * np.pi * np.round((ref - y) / (2.0 * np.pi))
        out.append((sm.t_s, sm.seg, y, y + nom.raw[name], y + aug.raw[name], sset is d.ctx.test))
    return out


def _top_channels(d: Diagnosis, n: int = 6) -> list[str]:
    ranked = sorted(d.gap_before.normalised, key=lambda c: -d.gap_before.normalised[c])
    return ranked[:n]


def _broken(seg: np.ndarray, *arrays: np.ndarray) -> list[np.ndarray]:
    """The arrays with a NaN after each segment's samples, so one line draws every segment
    without joining them (samples are in time order within a segment)."""
    order = np.argsort(seg, kind="stable")
    seg = seg[order]
    ends = np.nonzero(np.diff(seg))[0] + 1
    return [np.insert(a[order].astype(float), ends, np.nan) for a in arrays]


def plot_tracks(d: Diagnosis, path: Path) -> None:
    import matplotlib.pyplot as plt

    chans = _top_channels(d)
    fig, axes = plt.subplots(len(chans), 1, figsize=(12, 2.2 * len(chans)), sharex=True, squeeze=False)
    for ax, name in zip(axes[:, 0], chans):
        ch = d.data.channels[name]
        y = np.unwrap(ch.values) if name == "yaw_rad" else ch.values
        ax.plot(ch.t_s, y, color="0.3", lw=0.8, label="measured")
        for t, seg, _, nom, aug, held in _tracks(d, name):
            # One line per model and set, broken between segments (a line per segment made
            # a 6-minute flight's plot 1,400 artists and seconds to draw).
            tt, nn, aa = _broken(seg, t, nom, aug)
            ax.plot(tt, nn, color="tab:red", lw=1.0, label=None if held else "nominal model")
            ax.plot(tt, aa, color="tab:blue", lw=1.0, ls="--", label=None if held else "augmented model")
            if held:
                spans = [(t[seg == s][0], t[seg == s][-1] - t[seg == s][0]) for s in np.unique(seg)]
                ax.broken_barh(spans, (0, 1), transform=ax.get_xaxis_transform(), color="0.9", zorder=-1)
        ax.set_ylabel(f"{name}\n[{unit_of(name)}]")
    axes[0, 0].legend(loc="upper right", fontsize=8, ncol=3)
    axes[0, 0].set_title("measured vs nominal vs augmented (segments re-started from the measured state; "
                         "grey = held out)", fontsize=9)
    axes[-1, 0].set_xlabel("vehicle time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_residuals(d: Diagnosis, path: Path) -> None:
    import matplotlib.pyplot as plt

    chans = _top_channels(d)
    fig, axes = plt.subplots(len(chans), 2, figsize=(12, 2.0 * len(chans)), squeeze=False,
                             gridspec_kw={"width_ratios": [4, 1]})
    for row, name in zip(axes, chans):
        noise = d.data.channels[name].noise
        before_all, after_all, ts, rbs, ras = [], [], [], [], []
        for t, _seg, y, nom, aug, held in _tracks(d, name):
            rb, ra = (nom - y) / noise, (aug - y) / noise
            ts.append(t)
            rbs.append(rb)
            ras.append(ra)
            if held:
                before_all.append(rb)
                after_all.append(ra)
        if ts:
            # pixel markers, one artist per model: a 6-minute flight has ~20,000 residuals per
            # channel in 120 segments; "." markers, or an artist per segment, took seconds
            t = np.concatenate(ts)
            row[0].plot(t, np.concatenate(rbs), ",", color="tab:red")
            row[0].plot(t, np.concatenate(ras), ",", color="tab:blue")
        row[0].set_ylabel(f"{name}\n[noise]")
        if before_all:
            b, a = np.concatenate(before_all), np.concatenate(after_all)
            lim = max(np.percentile(np.abs(b), 99), 3.0)
            bins = np.linspace(-lim, lim, 41)
            row[1].hist(b, bins=bins, color="tab:red", alpha=0.6, label="nominal", histtype="stepfilled")
            row[1].hist(a, bins=bins, color="tab:blue", alpha=0.6, label="augmented", histtype="stepfilled")
    axes[0, 0].set_title(
        "residuals (model - measured) in units of sensor noise: red nominal, blue augmented", fontsize=9
    )
    axes[0, 1].set_title("held out", fontsize=9)
    axes[0, 1].legend(fontsize=7)
    axes[-1, 0].set_xlabel("vehicle time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_gap_map(d: Diagnosis, path: Path) -> None:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    mats = []
    for loc in (d.before, d.after):
        mats.append(
            np.array(
                [
                    [np.nan if loc.dof_by_regime[dof][r] is None else loc.dof_by_regime[dof][r] for r in REGIMES]
                    for dof in DOFS
                ]
            )
        )
    vmax = np.nanmax(mats[0]) if np.isfinite(mats[0]).any() else 1.0
    for ax, mat, title in zip(axes, mats, ("nominal model", "augmented model")):
        im = ax.imshow(mat, cmap="magma_r", vmin=0.0, vmax=max(vmax, 1.0), aspect="auto")
        ax.set_xticks(range(len(REGIMES)), REGIMES, rotation=30, ha="right", fontsize=8)
        ax.set_yticks(range(len(DOFS)), DOFS)
        for i in range(len(DOFS)):
            for j in range(len(REGIMES)):
                if np.isfinite(mat[i, j]):
                    ax.text(
                        j,
                        i,
                        f"{mat[i, j]:.1f}",
                        ha="center",
                        va="center",
                        fontsize=7,
                        color="white" if mat[i, j] > 0.6 * vmax else "black",
                    )
        ax.set_title(f"gap by DOF and regime, {title} [x noise]", fontsize=9)
    fig.colorbar(im, ax=axes, shrink=0.8)
    fig.savefig(path, dpi=90, bbox_inches="tight")
    plt.close(fig)


def plot_gap_by_channel(d: Diagnosis, path: Path) -> None:
    import matplotlib.pyplot as plt

    chans = list(d.gap_before.normalised)
    x = np.arange(len(chans))
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(12, 6), gridspec_kw={"height_ratios": [3, 2]})
    ax.bar(x - 0.2, [d.gap_before.normalised[c] for c in chans], 0.4, color="tab:red", label="nominal")
    ax.bar(x + 0.2, [d.gap_after.normalised.get(c, np.nan) for c in chans], 0.4, color="tab:blue", label="augmented")
    ax.axhline(1.0, color="0.4", lw=0.8, ls=":")
    ax.set_xticks(x, chans, rotation=20, fontsize=8)
    ax.set_ylabel("held-out RMSE / noise")
    ax.set_yscale("log")
    ax.legend()
    ax.set_title(f"held-out gap per channel: total {d.gap_before.total:.2f} -> {d.gap_after.total:.2f}", fontsize=9)
    ax2.plot(d.before.segment_t0_s, d.before.segment_total, "o-", ms=3, color="tab:red", label="nominal")
    ax2.plot(d.after.segment_t0_s, d.after.segment_total, "o-", ms=3, color="tab:blue", label="augmented")
    ax2.set_yscale("log")
    ax2.set_xlabel("segment start, vehicle time [s]")
    ax2.set_ylabel("segment gap / noise")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_candidates(d: Diagnosis, path: Path) -> None:
    import matplotlib.pyplot as plt

    rows = sorted(zip(d.scores, d.fits), key=lambda sf: sf[0].heldout_total)
    names = [s.effect for s, _ in rows]
    vals = [s.heldout_total for s, _ in rows]
    colors = [
        "tab:green" if s.effect == d.decision.chosen else ("0.7" if s.status != "fitted" else "tab:gray")
        for s, _ in rows
    ]
    fig, ax = plt.subplots(figsize=(9, 0.35 * len(rows) + 1.5))
    ax.barh(range(len(rows)), vals, color=colors)
    ax.axvline(d.gap_before.total, color="tab:red", ls="--", lw=1, label="nominal")
    ax.axvline(d.gap_before.total * (1 - MIN_IMPROVEMENT), color="tab:red", ls=":", lw=1, label="margin to name it")
    ax.set_yticks(
        range(len(rows)),
        [f"{n} ({s.status})" if s.status != "fitted" else n for (s, _), n in zip(rows, names)],
        fontsize=8,
    )
    ax.invert_yaxis()
    ax.set_xscale("log")
    ax.set_xlabel("held-out total gap [x noise]")
    ax.legend(fontsize=8)
    ax.set_title(f"candidates: verdict {d.decision.effect}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


class Plotter:
    """The report's PNGs: drawn by `workers` forked processes while the caller goes on
    (matplotlib's layout and text took ~3 s of a 6-minute flight's report on one core), or in
    this process on exit with one worker. `failed`: what went wrong, if anything."""

    def __init__(self, jobs: list, workers: int) -> None:
        self.jobs, self.failed = jobs, ""
        self.map = ForkedMap(self._draw, len(jobs), min(workers, 2))

    def _draw(self, i: int) -> str:
        fn, *args = self.jobs[i]
        try:
            fn(*args)
        except Exception as exc:
            return f"{args[-1].name}: {type(exc).__name__}: {exc}"
        return ""

    def __enter__(self) -> Plotter:
        if self.map.parallel:
            import matplotlib.pyplot  # noqa: F401 - imported once here, inherited by the forked workers
        self.map.__enter__()
        return self

    def __exit__(self, *exc) -> None:
        try:
            results = [r for _, r in self.map] if exc[0] is None else []
        finally:
            self.map.__exit__(*exc)
        self.failed = "; ".join(r for r in results if r)
