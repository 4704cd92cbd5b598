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

from rov_hil.diagnose.augment import augmented_vehicle_text
from rov_hil.diagnose.follows import follows_json, plot_follows
from rov_hil.diagnose.gap import channels_made_worse, unit_of
from rov_hil.diagnose.plots import (
    PLOTS,
    Plotter,
    plot_candidates,
    plot_gap_by_channel,
    plot_gap_map,
    plot_residuals,
    plot_tracks,
)
from rov_hil.diagnose.report_md import report_markdown
from rov_hil.diagnose.select import AMBIGUITY, MIN_BIC_EVIDENCE, MIN_IMPROVEMENT, Verdict
from rov_hil.diagnose.workflow import Diagnosis
from rov_hil.files import staged_folder
from rov_hil.model.effects import EXTRA_FORCE
from rov_hil.model.force_terms import words as term_words

# Every file write_report makes in its folder (what `hil diagnose --out DIR` will not replace
# without --force).
REPORT_FILES = ("report.md", "report.json", "vehicle.toml", "diagnosis.rrd", *PLOTS)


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


def found_terms_json(d: Diagnosis) -> dict:
    """The term search: what it proposed (sparse regression, with intervals), how the
    proposal did on the held-out segments, and the terms kept (fitted by replay)."""
    ts = d.terms
    if ts is None:
        why = ("the nominal model is at the noise floor" if d.verdict is Verdict.NONE
               else "the library's effects leave the gap within the naming margin of the noise floor")
        return {"searched": False, "why": why}
    kept = next((f for f in [d.chosen, *(x.fit for x in d.further)] if f is not None and f.effect == EXTRA_FORCE), None)
    out = {
        "searched": True,
        "reason": ts.reason,
        "proposed": {f.dof: {"words": f.words(), "explained_heldout": round(f.explained, 3),
                             "terms": {t: {"value": _num(c), "ci95": [_num(lo), _num(hi)]}
                                       for t, c, (lo, hi) in zip(f.terms, f.coef, f.ci95)}} for f in ts.proposed},
        "heldout_total": _num(ts.score.heldout_total, 4) if ts.score is not None else None,
        "kept": kept is not None,
    }
    if kept is not None:
        out["words"] = term_words(dict(d.augmented.effects.values.get(EXTRA_FORCE, {})))
        out["parameters"] = fit_parameters_json(kept)
    return out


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
        "verdict": d.verdict.value,
        "headline": d.headline,
        "left": d.left,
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
        "change": d.change.as_json() if d.change is not None else None,
        "set_search": d.set_log,
        "found_terms": found_terms_json(d),
        "follows": follows_json(d.forces) if d.forces is not None else {},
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
        "log": d.data.log.as_json() if d.data.log is not None else {},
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


def _change_note(d: Diagnosis, effect: str) -> str:
    if d.change is None or d.change.effect != effect:
        return ""
    return f";\nchanged during the flight: {d.change.words()}; this file keeps the later value"


def write_report(d: Diagnosis, out_dir: str | Path, *, rrd: bool = True, workers: int = 1, wear=None) -> dict:
    """Write report.json, report.md, the plots, vehicle.toml and the .rrd into out_dir
    (the plots on `workers` processes). `wear`: the flight's relay wear (core.wear's report,
    from link.flightlog.flight_wear), added to both reports when given.

    The files are written into a folder beside out_dir and moved into it when all are done
    (rov_hil.files.staged_folder): a report that fails halfway leaves out_dir as it was."""
    with staged_folder(out_dir) as staged:
        return _write_report(d, staged, rrd=rrd, workers=workers, wear=wear)


def _write_report(d: Diagnosis, out: Path, *, rrd: bool, workers: int, wear) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    stamp = _dt.datetime.now().strftime("%Y-%m-%d %H:%M")
    if d.chosen is not None:
        ci = ", ".join(
            f"{p}={v:.4g}"
            for p, v in zip(d.chosen.params, d.chosen.theta)
            if d.chosen.revealed.get(p) and not d.chosen.snapped.get(p)
        )
        if d.chosen.effect == EXTRA_FORCE:
            ci = "; ".join(term_words(dict(d.augmented.effects.values.get(EXTRA_FORCE, {}))))
        header = (
            f"added by `hil diagnose` on {stamp} from {Path(d.source).name}: {d.decision.effect} ({ci});\n"
            f"held-out gap {d.gap_before.total:.2f} -> {d.gap_after.total:.2f} x sensor noise"
            + (f" with {' and '.join(d.effects)}" if d.further else "")
            + _change_note(d, d.chosen.effect)
        )
    else:
        header = f"`hil diagnose` on {stamp} from {Path(d.source).name}: no effect found; vehicle unchanged"
    revealed = (
        {p: ok and not d.chosen.snapped.get(p, False) for p, ok in d.chosen.revealed.items()}
        if d.chosen is not None
        else None
    )
    more = []
    for f in d.further:
        vals = ", ".join(
            f"{p}={v:.4g}"
            for p, v in zip(f.fit.params, f.fit.theta)
            if f.fit.revealed.get(p) and not f.fit.snapped.get(p)
        )
        more.append(
            (
                f.fit.effect,
                f"added by `hil diagnose` on {stamp} from {Path(d.source).name}: {f.fit.effect} ({vals}),\n"
                f"found after {', '.join(d.effects[: d.effects.index(f.fit.effect)])}; held-out gap "
                f"{f.gap_before.total:.2f} -> {f.gap_after.total:.2f} x sensor noise" + _change_note(d, f.fit.effect),
                {p: ok and not f.fit.snapped.get(p, False) for p, ok in f.fit.revealed.items()},
            )
        )
    (out / "vehicle.toml").write_text(
        augmented_vehicle_text(d.vehicle, d.augmented, d.decision.chosen, header, revealed, more), encoding="utf-8"
    )
    js = report_json(d, out)
    jobs = [
        (plot_residuals, d, out / "residuals.png"),
        (plot_tracks, d, out / "tracks.png"),
        (plot_gap_by_channel, d, out / "gap_by_channel.png"),
        (plot_gap_map, d, out / "gap_map.png"),
        (plot_candidates, d, out / "candidates.png"),
    ]
    if d.forces is not None:
        jobs.insert(1, (plot_follows, d.forces, out / "follows.png"))
    with Plotter(jobs, workers) as plotting:
        if rrd:  # meanwhile, in this process
            from rov_hil.diagnose.rrd import write_rrd

            write_rrd(d, out / "diagnosis.rrd")
    if plotting.failed:
        raise RuntimeError(f"{out}: a plot could not be drawn: {plotting.failed}")
    md = report_markdown(d, js)
    if wear is not None:
        js["relay_wear"] = wear.as_json()
        md = md.rstrip("\n") + "\n\n" + "\n".join(wear.markdown()) + "\n"
    (out / "report.json").write_text(json.dumps(js, indent=2), encoding="utf-8")
    (out / "report.md").write_text(md, encoding="utf-8")
    return js


__all__ = ["PLOTS", "REPORT_FILES", "report_json", "write_report"]
