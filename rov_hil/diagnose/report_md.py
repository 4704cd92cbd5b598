"""The diagnosis told to a person: report.md, from the same record as report.json."""

from __future__ import annotations

from pathlib import Path

from rov_hil.diagnose.gap import unit_of
from rov_hil.diagnose.localise import DOFS, REGIMES
from rov_hil.diagnose.select import AMBIGUITY, MIN_BIC_EVIDENCE, MIN_IMPROVEMENT, Verdict
from rov_hil.diagnose.workflow import Diagnosis
from rov_hil.model.effects import EXTRA_FORCE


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
    named = " + ".join(f"`{e}`" for e in d.effects)
    if d.verdict is Verdict.UNEXPLAINED:
        first = f"unexplained: {d.headline}" + (" (found terms added)" if EXTRA_FORCE in d.effects else "")
    elif d.verdict is Verdict.NONE:
        first = f"none: the model agrees with the flight to the noise floor ({d.gap_before.total:.2f} x noise)"
    elif d.verdict is Verdict.PARTIAL:
        first = f"partial: {named}; {d.left.split('; left: ')[-1]} left"
    else:
        first = f"{d.verdict}: {named} ({d.headline})"
    L.append(f"# `{Path(d.source).name}`: {first}\n")
    verdict = d.decision.effect
    also = "".join(f", then `{f.fit.effect}`" for f in d.further)
    L.append(f"**Verdict: `{d.verdict}`** (effect `{verdict}`{also}) - {d.decision.reason}.\n")
    if d.verdict is Verdict.UNEXPLAINED:
        L.append(f"No effect of the library closes the held-out gap by the naming margin. Where it is and what it "
                 f"follows: **{d.headline}** (see *What the gap follows*).\n")
    elif d.verdict is Verdict.PARTIAL:
        L.append(f"The effects named explain only part of the flight: {d.left}. The gap left stays above the "
                 "noise floor by more than the naming margin, so the model is still missing something there.\n")
    if d.change is not None:
        L.append(f"**Changed during the flight:** {d.change.words()} (the flight's clock). `vehicle.toml` keeps "
                 "the later value: the vehicle as it is now.\n")
    ft = js["found_terms"]
    if ft.get("searched"):
        L.append("**Term search** (sparse regression of the residual forces over the catalogue of terms, the "
                 f"threshold chosen on the held-out segments): {ft['reason']}.\n")
        for p in ft["proposed"].values():
            cis = "; ".join(f"{t} {v['value']:.4g} [{v['ci95'][0]:.4g}, {v['ci95'][1]:.4g}]"
                            for t, v in p["terms"].items())
            L.append(
                f"- proposed: {p['words']} (explains {100 * p['explained_heldout']:.0f}% of the held-out "
                f"residual force; 95% intervals: {cis})"
            )
        L.append("")
        if ft.get("kept"):
            L.append(
                "Kept in `vehicle.toml` as `[effects.extra_force]`, fitted by replay: " + "; ".join(ft["words"]) + ".\n"
            )
    if d.set_log:
        L.append("Set of effects: " + "; ".join(d.set_log) + ".\n")
    if verdict == "ambiguous":
        L.append(
            f"The candidates that explain the flight equally well: {', '.join(d.decision.tied)}. "
            f"`vehicle.toml` carries the best-scoring one, `{d.decision.chosen}`; a flight that exercises "
            "the difference between them (see below) would settle it.\n"
        )
    if d.chosen is not None:
        L += _parameter_table(d.chosen.effect, js["parameters"])
    for f in js["further_effects"]:
        how = (
            f["reason"]
            if f["reason"].startswith("swapped in")
            else f"against the model with the effects above added: {f['reason']}"
        )
        L.append(
            f"**Also: `{f['effect']}`** - {how} "
            f"(held-out gap {f['gap_before_total']:.2f} -> {f['gap_after_total']:.2f} x noise).\n"
        )
        L += _parameter_table(f["effect"], f["parameters"])
    if d.further_search and d.chosen is not None:
        L.append(f"Further effects: {d.further_search}.\n")
    if d.chosen is None:
        L.append(
            f"Nothing was added: on the held-out segments the nominal model is off by "
            f"**{d.gap_before.total:.2f}** times the sensor noise (1.0 is the noise floor), and "
            "`vehicle.toml` is the input vehicle unchanged.\n"
        )
    else:
        L.append(
            f"Held-out gap: **{d.gap_before.total:.2f} -> {d.gap_after.total:.2f}** times sensor noise "
            f"({100 * js['gap_reduction']:.0f}% smaller; 1.0 is the noise floor).\n"
        )
    L.append("| channel | unit | noise | nominal RMSE | augmented RMSE | change |\n|---|---|---|---|---|---|")
    for c in d.gap_before.rmse:
        ch = js["channel_change"].get(c)
        L.append(
            f"| {c} | {unit_of(c)} | {d.data.channels[c].noise:.3g} | {d.gap_before.rmse[c]:.4g} | "
            f"{d.gap_after.rmse.get(c, float('nan')):.4g} | {'' if ch is None else f'{100 * ch:+.0f}%'} |"
        )
    L.append("")
    if d.chosen is not None:
        floor = [
            c
            for c, ch in js["channel_change"].items()
            if ch is not None and ch > 0.05 and c not in js["channels_made_worse"]
        ]
        if js["channels_made_worse"]:
            L.append(f"Made worse by more than 5%: {', '.join(js['channels_made_worse'])}.\n")
        else:
            L.append(
                "No channel made worse by more than 5%"
                + (
                    f" ({', '.join(floor)} moved by more, but stayed within 5% of its sensor-noise floor)"
                    if floor
                    else ""
                )
                + ".\n"
            )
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
    L.append(
        "\nShare of the compared time in each regime: "
        + ", ".join(f"{r} {100 * v:.0f}%" for r, v in d.before.regime_share.items())
        + ".\n"
    )
    if d.before.windows:
        L.append(
            "Worst windows: "
            + "; ".join(
                f"{w['t0_s']:.1f}-{w['t1_s']:.1f} s ({w['total']:.1f}x noise, mostly {w['channel']})"
                for w in d.before.windows
            )
            + ".\n"
        )
    L.append("![gap map](gap_map.png)\n")
    if js["follows"]:
        L.append("## What the gap follows\n")
        L.append(
            "The residual generalised force of each degree of freedom (what the nominal model misses at the "
            "measured states, over 0.5 s windows) against every candidate quantity; r is the correlation.\n"
        )
        L.append("| DOF | residual RMS | follows (r) |\n|---|---|---|")
        for dof, row in js["follows"]["dofs"].items():
            unit = "N" if dof in ("surge", "sway", "heave") else "N m"
            fl = ", ".join(f"{f['words']} ({f['r']:+.2f})" for f in row["follows"])
            L.append(f"| {dof} | {row['rms']:.3g} {unit} | {fl} |")
        L.append("\n![what the gap follows](follows.png)\n")

    L.append("## Candidates\n")
    L.append(
        f"Each effect of the library was fitted to the training segments (two in three) and scored on "
        f"the held-out third. To be named, an effect must cut the held-out gap by at least "
        f"{100 * MIN_IMPROVEMENT:.0f}% and lower the BIC by at least {MIN_BIC_EVIDENCE:.0f}; two that both "
        f"qualify within {100 * AMBIGUITY:.0f}% of each other are `ambiguous`.\n"
    )
    L.append(
        "| effect | status | held-out gap | change | dAIC | dBIC | fitted parameters |\n|---|---|---|---|---|---|---|"
    )
    for c in js["candidates"]:
        params = ", ".join(f"{k}={v:.4g}" for k, v in c["parameters"].items() if k not in c["not_revealed"])
        L.append(
            f"| {c['effect']} | {c['status']} | {c['heldout_total']:.3f} | {-100 * c['improvement']:+.1f}% | "
            f"{c['delta_aic'] if c['delta_aic'] is not None else '-'} | "
            f"{c['delta_bic'] if c['delta_bic'] is not None else '-'} | {params} |"
        )
    L.append("\n![candidates](candidates.png)\n")
    if js["unidentifiable"]:
        L.append("### What this flight cannot reveal\n")
        for name, why in js["unidentifiable"].items():
            L.append(f"- `{name}`: {why}")
        L.append("")
    if js["parametrisation"]:
        L.append(
            "How some candidates are fitted: "
            + "; ".join(f"`{k}`: {v}" for k, v in js["parametrisation"].items())
            + ".\n"
        )

    L.append("## Measured vs nominal vs augmented\n")
    L.append(
        f"The flight is cut into {len(d.plan.t0_s)} segments of {d.plan.length_s:g} s, each replayed from the "
        f"measured state (multiple shooting: the start velocities and yaw rate are estimated with each fit, "
        f"within their measurement noise); {int(d.plan.held_out.sum())} of them (shaded) are held out and "
        "never used for fitting.\n"
    )
    L.append("![tracks](tracks.png)\n")
    L.append("![residuals](residuals.png)\n")
    L.append(
        "Files: `vehicle.toml` (the vehicle with the effects added: `hil sim --vehicle DIR/vehicle.toml`), "
        "`report.json`, `diagnosis.rrd` (the three tracks; open with `rerun diagnosis.rrd`).\n"
    )
    L.append(f"Diagnosed in {d.timings_s.get('total_s', 0):.1f} s.\n")
    return "\n".join(L)


__all__ = ["report_markdown"]
