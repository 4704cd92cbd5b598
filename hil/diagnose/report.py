"""The diagnosis as files: report.json, report.md with PNG plots, vehicle.toml.

The JSON holds the machine-readable verdict (effect, parameters with 95% intervals, held-out
gaps before and after, every candidate's score, the localisation); the Markdown tells the
same story to a person, with the plots beside it.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
from pathlib import Path

import numpy as np

from hil.diagnose.augment import augmented_vehicle_text
from hil.diagnose.gap import channels_made_worse, unit_of
from hil.diagnose.localise import DOFS, REGIMES
from hil.diagnose.select import AMBIGUITY, MIN_BIC_EVIDENCE, MIN_IMPROVEMENT
from hil.diagnose.workflow import Diagnosis

PLOTS = ("tracks.png", "residuals.png", "gap_map.png", "gap_by_channel.png", "candidates.png")


def _num(v, nd=6):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return None
    return round(float(v), nd)


def parameters_json(d: Diagnosis) -> dict:
    """The chosen effect's parameters in library names: value, 95% interval, revealed."""
    return fit_parameters_json(d.chosen)


def fit_parameters_json(fit) -> dict:
    """One fitted effect's parameters: value, 95% interval, revealed (held, tied)."""
    if fit is None:
        return {}
    out = {}
    for name, value, (lo, hi) in zip(fit.params, fit.theta, fit.ci95):
        revealed = fit.revealed.get(name, False)
        held = bool(fit.snapped.get(name, False))
        entry = {"value": _num(value), "ci95": [_num(lo), _num(hi)] if revealed and not held else None,
                 "revealed": revealed}
        if held:
            # Fitted within its resolution of the vehicle file's value: kept at that value.
            entry["held_at_vehicle_value"] = True
        if name in fit.tied:
            # The flight cannot separate it from its partner: it moves with it.
            entry["tied_to"] = fit.tied[name]
        out[name] = entry
    return out


def identifiability(d: Diagnosis) -> dict:
    """Effects and parameters this flight cannot reveal, with the reason."""
    out = dict(d.unrevealed)
    for f in d.fits:
        hidden = [p for p, ok in f.revealed.items() if not ok]
        if hidden and f.effect not in out:
            out[f.effect] = f"not revealed by this flight: {', '.join(hidden)} (held at the vehicle file's value)"
    return out


def parametrisation(d: Diagnosis) -> dict:
    """How candidates are fitted where that differs from the library's full parameter set."""
    return {c.effect: c.note for c in d.candidates if c.note}


def report_json(d: Diagnosis, out_dir: Path) -> dict:
    reduction = 1.0 - d.gap_after.total / d.gap_before.total if d.gap_before.total > 0 else 0.0
    worse = {c: _num(d.gap_after.rmse[c] / d.gap_before.rmse[c] - 1.0, 4)
             for c in d.gap_before.rmse if d.gap_before.rmse[c] > 0 and c in d.gap_after.rmse}
    candidates = []
    for s, f in zip(d.scores, d.fits):
        candidates.append({
            "effect": s.effect,
            "status": s.status,
            "heldout_total": _num(s.heldout_total, 4),
            "improvement": _num(s.improvement, 4),
            "delta_aic": _num(s.delta_aic, 1),
            "delta_bic": _num(s.delta_bic, 1),
            "free_parameters": s.free_parameters,
            "parameters": {p: _num(v) for p, v in zip(f.params, f.theta)},
            "not_revealed": [p for p, ok in f.revealed.items() if not ok],
            "note": s.note or ("stopped early: no gain over the nominal model over 1.5 s" if f.stopped_early else ""),
        })
    candidates.sort(key=lambda c: (c["status"] != "fitted", c["heldout_total"]))
    return {
        "flight": d.source,
        "vehicle": d.vehicle.source,
        "effect": d.decision.effect,
        "reason": d.decision.reason,
        "ambiguous_between": d.decision.tied,
        "written_effect": d.decision.chosen,
        "parameters": parameters_json(d),
        "effects": d.effects,
        "further_effects": [{
            "effect": f.fit.effect, "reason": f.decision.reason, "parameters": fit_parameters_json(f.fit),
            "gap_before_total": _num(f.gap_before.total, 4), "gap_after_total": _num(f.gap_after.total, 4),
        } for f in d.further],
        "further_search": d.further_search,
        "gap_before": d.gap_before.as_json(),
        "gap_after": d.gap_after.as_json(),
        "gap_units": {c: unit_of(c) for c in d.gap_before.rmse} | {"total": "RMS over channels of RMSE / sensor noise"},
        "gap_normalised_before": {c: _num(v, 3) for c, v in d.gap_before.normalised.items()},
        "gap_normalised_after": {c: _num(v, 3) for c, v in d.gap_after.normalised.items()},
        "gap_reduction": _num(reduction, 4),
        "channel_change": worse,
        "channels_made_worse": channels_made_worse(d.gap_before, d.gap_after),
        "candidates": candidates,
        "disagreement": d.before.as_json(),
        "disagreement_after": d.after.as_json(),
        "unidentifiable": identifiability(d),
        "parametrisation": parametrisation(d),
        "channels_compared": sorted(d.data.channels),
        "channels_unavailable": d.data.unavailable,
        "sensor_noise": {c: _num(ch.noise, 6) for c, ch in d.data.channels.items()},
        "notes": d.data.notes,
        "segments": {
            "length_s": d.plan.length_s, "count": int(len(d.plan.t0_s)), "held_out": int(d.plan.held_out.sum()),
            "replay_dt_s": d.plan.dt_s, "warmup_s": d.plan.warmup_s,
            "start_corrections": [["north", "east", "down", "qw", "qx", "qy", "qz", "u", "v", "w", "p", "q", "r"][i]
                                  for i in d.ctx.nuis.index],
        },
        "rules": {"min_improvement": MIN_IMPROVEMENT, "min_bic_evidence": MIN_BIC_EVIDENCE, "ambiguity": AMBIGUITY},
        "timing_s": {k: _num(v, 2) for k, v in d.timings_s.items()},
        "outputs": {"vehicle": "vehicle.toml", "markdown": "report.md", "rrd": "diagnosis.rrd", "plots": list(PLOTS)},
    }


# -- plots ------------------------------------------------------------------------------------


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
            y = np.unwrap(y)
        out.append((sm.t_s, sm.seg, y, y + nom.raw[name], y + aug.raw[name], sset is d.ctx.test))
    return out


def _top_channels(d: Diagnosis, n: int = 6) -> list[str]:
    ranked = sorted(d.gap_before.normalised, key=lambda c: -d.gap_before.normalised[c])
    return ranked[:n]


def plot_tracks(d: Diagnosis, path: Path) -> None:
    import matplotlib.pyplot as plt

    chans = _top_channels(d)
    fig, axes = plt.subplots(len(chans), 1, figsize=(12, 2.2 * len(chans)), sharex=True, squeeze=False)
    for ax, name in zip(axes[:, 0], chans):
        ch = d.data.channels[name]
        y = np.unwrap(ch.values) if name == "yaw_rad" else ch.values
        ax.plot(ch.t_s, y, color="0.3", lw=0.8, label="measured")
        for t, seg, _, nom, aug, held in _tracks(d, name):
            for s in np.unique(seg):
                m = seg == s
                ax.plot(t[m], nom[m], color="tab:red", lw=1.0, label="nominal model" if s == 0 and not held else None)
                ax.plot(t[m], aug[m], color="tab:blue", lw=1.0, ls="--",
                        label="augmented model" if s == 0 and not held else None)
                if held:
                    ax.axvspan(t[m][0], t[m][-1], color="0.9", zorder=-1)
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
        before_all, after_all = [], []
        for t, seg, y, nom, aug, held in _tracks(d, name):
            rb, ra = (nom - y) / noise, (aug - y) / noise
            row[0].plot(t, rb, ".", ms=1.0, color="tab:red")
            row[0].plot(t, ra, ".", ms=1.0, color="tab:blue")
            if held:
                before_all.append(rb)
                after_all.append(ra)
        row[0].set_ylabel(f"{name}\n[noise]")
        if before_all:
            b, a = np.concatenate(before_all), np.concatenate(after_all)
            lim = max(np.percentile(np.abs(b), 99), 3.0)
            bins = np.linspace(-lim, lim, 41)
            row[1].hist(b, bins=bins, color="tab:red", alpha=0.6, label="nominal")
            row[1].hist(a, bins=bins, color="tab:blue", alpha=0.6, label="augmented")
    axes[0, 0].set_title("residuals (model - measured) in units of sensor noise: red nominal, blue augmented", fontsize=9)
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
        mats.append(np.array([[np.nan if loc.dof_by_regime[dof][r] is None else loc.dof_by_regime[dof][r]
                               for r in REGIMES] for dof in DOFS]))
    vmax = np.nanmax(mats[0]) if np.isfinite(mats[0]).any() else 1.0
    for ax, mat, title in zip(axes, mats, ("nominal model", "augmented model")):
        im = ax.imshow(mat, cmap="magma_r", vmin=0.0, vmax=max(vmax, 1.0), aspect="auto")
        ax.set_xticks(range(len(REGIMES)), REGIMES, rotation=30, ha="right", fontsize=8)
        ax.set_yticks(range(len(DOFS)), DOFS)
        for i in range(len(DOFS)):
            for j in range(len(REGIMES)):
                if np.isfinite(mat[i, j]):
                    ax.text(j, i, f"{mat[i, j]:.1f}", ha="center", va="center", fontsize=7,
                            color="white" if mat[i, j] > 0.6 * vmax else "black")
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
    colors = ["tab:green" if s.effect == d.decision.chosen else ("0.7" if s.status != "fitted" else "tab:gray")
              for s, _ in rows]
    fig, ax = plt.subplots(figsize=(9, 0.35 * len(rows) + 1.5))
    ax.barh(range(len(rows)), vals, color=colors)
    ax.axvline(d.gap_before.total, color="tab:red", ls="--", lw=1, label="nominal")
    ax.axvline(d.gap_before.total * (1 - MIN_IMPROVEMENT), color="tab:red", ls=":", lw=1, label="margin to name it")
    ax.set_yticks(range(len(rows)), [f"{n} ({s.status})" if s.status != "fitted" else n for (s, _), n in zip(rows, names)],
                  fontsize=8)
    ax.invert_yaxis()
    ax.set_xscale("log")
    ax.set_xlabel("held-out total gap [x noise]")
    ax.legend(fontsize=8)
    ax.set_title(f"candidates: verdict {d.decision.effect}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


# -- markdown ---------------------------------------------------------------------------------


def _parameter_table(effect: str, params: dict) -> list[str]:
    L = []
    L.append("| parameter | value | 95% interval |\n|---|---|---|")
    for name, p in params.items():
        if p.get("held_at_vehicle_value"):
            ci = "no change from the vehicle file (fit within its resolution)"
        elif p["ci95"] is None:
            ci = "not revealed by this flight"
        else:
            ci = f"[{p['ci95'][0]:.4g}, {p['ci95'][1]:.4g}]"
        if p.get("tied_to"):
            ci += f"; moves with `{p['tied_to']}` (this flight cannot separate the two)"
        L.append(f"| `{effect}.{name}` | {p['value']:.4g} | {ci} |")
    L.append("")
    return L


def report_markdown(d: Diagnosis, js: dict) -> str:
    L = []
    L.append(f"# Model-gap diagnosis of `{Path(d.source).name}`\n")
    verdict = d.decision.effect
    also = "".join(f", then `{f.fit.effect}`" for f in d.further)
    L.append(f"**Verdict: `{verdict}`{also}** - {d.decision.reason}.\n")
    if verdict == "ambiguous":
        L.append(f"The candidates that explain the flight equally well: {', '.join(d.decision.tied)}. "
                 f"`vehicle.toml` carries the best-scoring one, `{d.decision.chosen}`; a flight that exercises "
                 "the difference between them (see below) would settle it.\n")
    if d.chosen is not None:
        L += _parameter_table(d.chosen.effect, js["parameters"])
    for f in js["further_effects"]:
        L.append(f"**Also: `{f['effect']}`** - against the model with the effects above added: {f['reason']} "
                 f"(held-out gap {f['gap_before_total']:.2f} -> {f['gap_after_total']:.2f} x noise).\n")
        L += _parameter_table(f["effect"], f["parameters"])
    if d.further_search and d.chosen is not None:
        L.append(f"Further effects: {d.further_search}.\n")
    if d.chosen is None:
        L.append(f"Nothing was added: on the held-out segments the nominal model is off by "
                 f"**{d.gap_before.total:.2f}** times the sensor noise (1.0 is the noise floor), and "
                 "`vehicle.toml` is the input vehicle unchanged.\n")
    else:
        L.append(f"Held-out gap: **{d.gap_before.total:.2f} -> {d.gap_after.total:.2f}** times sensor noise "
                 f"({100 * js['gap_reduction']:.0f}% smaller; 1.0 is the noise floor).\n")
    L.append("| channel | unit | noise | nominal RMSE | augmented RMSE | change |\n|---|---|---|---|---|---|")
    for c in d.gap_before.rmse:
        ch = js["channel_change"].get(c)
        L.append(f"| {c} | {unit_of(c)} | {d.data.channels[c].noise:.3g} | {d.gap_before.rmse[c]:.4g} | "
                 f"{d.gap_after.rmse.get(c, float('nan')):.4g} | {'' if ch is None else f'{100 * ch:+.0f}%'} |")
    L.append("")
    if d.chosen is not None:
        floor = [c for c, ch in js["channel_change"].items() if ch is not None and ch > 0.05
                 and c not in js["channels_made_worse"]]
        if js["channels_made_worse"]:
            L.append(f"Made worse by more than 5%: {', '.join(js['channels_made_worse'])}.\n")
        else:
            L.append("No channel made worse by more than 5%"
                     + (f" ({', '.join(floor)} moved by more, but stayed within 5% of its sensor-noise floor)"
                        if floor else "") + ".\n")
    if d.data.unavailable:
        L.append("Channels not compared: " + "; ".join(f"{c} ({why})" for c, why in d.data.unavailable.items()) + ".\n")
    if d.data.notes:
        L.append("Notes on the log: " + "; ".join(d.data.notes) + ".\n")
    L.append("![held-out gap per channel](gap_by_channel.png)\n")

    L.append("## Where the nominal model disagrees\n")
    dofs = sorted(((k, v) for k, v in d.before.dof_total.items() if v is not None), key=lambda kv: -kv[1])
    L.append("Degrees of freedom by gap (x noise): " + ", ".join(f"{k} {v:.1f}" for k, v in dofs) + ".\n")
    L.append("| DOF | " + " | ".join(REGIMES) + " |\n|---|" + "---|" * len(REGIMES))
    for dof in DOFS:
        row = d.before.dof_by_regime[dof]
        L.append(f"| {dof} | " + " | ".join("-" if row[r] is None else f"{row[r]:.1f}" for r in REGIMES) + " |")
    L.append("\nShare of the compared time in each regime: "
             + ", ".join(f"{r} {100 * v:.0f}%" for r, v in d.before.regime_share.items()) + ".\n")
    if d.before.windows:
        L.append("Worst windows: " + "; ".join(f"{w['t0_s']:.1f}-{w['t1_s']:.1f} s ({w['total']:.1f}x noise, "
                                                f"mostly {w['channel']})" for w in d.before.windows) + ".\n")
    L.append("![gap map](gap_map.png)\n")

    L.append("## Candidates\n")
    L.append(f"Each effect of the library was fitted to the training segments (two in three) and scored on "
             f"the held-out third. To be named, an effect must cut the held-out gap by at least "
             f"{100 * MIN_IMPROVEMENT:.0f}% and lower the BIC by at least {MIN_BIC_EVIDENCE:.0f}; two that both "
             f"qualify within {100 * AMBIGUITY:.0f}% of each other are `ambiguous`.\n")
    L.append("| effect | status | held-out gap | change | dAIC | dBIC | fitted parameters |\n|---|---|---|---|---|---|---|")
    for c in js["candidates"]:
        params = ", ".join(f"{k}={v:.4g}" for k, v in c["parameters"].items() if k not in c["not_revealed"])
        L.append(f"| {c['effect']} | {c['status']} | {c['heldout_total']:.3f} | {-100 * c['improvement']:+.1f}% | "
                 f"{c['delta_aic'] if c['delta_aic'] is not None else '-'} | "
                 f"{c['delta_bic'] if c['delta_bic'] is not None else '-'} | {params} |")
    L.append("\n![candidates](candidates.png)\n")
    if js["unidentifiable"]:
        L.append("### What this flight cannot reveal\n")
        for name, why in js["unidentifiable"].items():
            L.append(f"- `{name}`: {why}")
        L.append("")
    if js["parametrisation"]:
        L.append("How some candidates are fitted: " + "; ".join(f"`{k}`: {v}" for k, v in js["parametrisation"].items())
                 + ".\n")

    L.append("## Measured vs nominal vs augmented\n")
    L.append(f"The flight is cut into {len(d.plan.t0_s)} segments of {d.plan.length_s:g} s, each replayed from the "
             f"measured state (multiple shooting: the start velocities and yaw rate are estimated with each fit, "
             f"within their measurement noise); {int(d.plan.held_out.sum())} of them (shaded) are held out and "
             "never used for fitting.\n")
    L.append("![tracks](tracks.png)\n")
    L.append("![residuals](residuals.png)\n")
    L.append(f"Files: `vehicle.toml` (the vehicle with the effect added: `hil sim --vehicle DIR/vehicle.toml`), "
             f"`report.json`, `diagnosis.rrd` (the three tracks; open with `rerun diagnosis.rrd`).\n")
    L.append(f"Diagnosed in {d.timings_s.get('total_s', 0):.1f} s.\n")
    return "\n".join(L)


def write_report(d: Diagnosis, out_dir: str | Path, *, rrd: bool = True) -> dict:
    """Write report.json, report.md, the plots, vehicle.toml and the .rrd into out_dir."""
    import matplotlib

    matplotlib.use("Agg")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stamp = _dt.datetime.now().strftime("%Y-%m-%d %H:%M")
    if d.chosen is not None:
        ci = ", ".join(f"{p}={v:.4g}" for p, v in zip(d.chosen.params, d.chosen.theta)
                       if d.chosen.revealed.get(p) and not d.chosen.snapped.get(p))
        header = (f"added by `hil diagnose` on {stamp} from {Path(d.source).name}: {d.decision.effect} ({ci});\n"
                  f"held-out gap {d.gap_before.total:.2f} -> {d.gap_after.total:.2f} x sensor noise"
                  + (f" with {' and '.join(d.effects)}" if d.further else ""))
    else:
        header = f"`hil diagnose` on {stamp} from {Path(d.source).name}: no effect found; vehicle unchanged"
    revealed = ({p: ok and not d.chosen.snapped.get(p, False) for p, ok in d.chosen.revealed.items()}
                if d.chosen is not None else None)
    more = []
    for f in d.further:
        vals = ", ".join(f"{p}={v:.4g}" for p, v in zip(f.fit.params, f.fit.theta)
                         if f.fit.revealed.get(p) and not f.fit.snapped.get(p))
        more.append((f.fit.effect,
                     f"added by `hil diagnose` on {stamp} from {Path(d.source).name}: {f.fit.effect} ({vals}),\n"
                     f"found after {', '.join(d.effects[:d.effects.index(f.fit.effect)])}; held-out gap "
                     f"{f.gap_before.total:.2f} -> {f.gap_after.total:.2f} x sensor noise",
                     {p: ok and not f.fit.snapped.get(p, False) for p, ok in f.fit.revealed.items()}))
    (out / "vehicle.toml").write_text(
        augmented_vehicle_text(d.vehicle, d.augmented, d.decision.chosen, header, revealed, more), encoding="utf-8")
    js = report_json(d, out)
    plot_tracks(d, out / "tracks.png")
    plot_residuals(d, out / "residuals.png")
    plot_gap_map(d, out / "gap_map.png")
    plot_gap_by_channel(d, out / "gap_by_channel.png")
    plot_candidates(d, out / "candidates.png")
    if rrd:
        from hil.diagnose.rrd import write_rrd

        write_rrd(d, out / "diagnosis.rrd")
    (out / "report.json").write_text(json.dumps(js, indent=2), encoding="utf-8")
    (out / "report.md").write_text(report_markdown(d, js), encoding="utf-8")
    return js


__all__ = ["PLOTS", "report_json", "write_report"]
