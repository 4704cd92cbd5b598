"""Blind benchmark of `hil diagnose`: confusion matrix, parameter errors, gap shrink, speed.

Flights are made with the emulated vehicle carrying one effect drawn at random from the
library (random magnitude, seeds the workflow never sees) plus sensor noise, and flights
with no effect; the diagnosis gets only the .tlog. Flights run in parallel over both cores.

    python bench/bench_diagnose.py              # >= 10 flights per effect + the 6-minute speed run
    python bench/bench_diagnose.py --quick      # 3 flights per effect, shorter flights
    python bench/bench_diagnose.py --record     # also append the results to bench/RESULTS.md
    python bench/bench_diagnose.py --flights 0 --pairs 10 --no-speed   # two hidden effects a flight
    python bench/bench_diagnose.py --flights 0 --outside 10 --no-speed # effects outside the library
    python bench/bench_diagnose.py --flights 0 --limits 2 --no-speed   # detection-limit curves (plot)
    python bench/bench_diagnose.py --flights 0 --no-speed --families swell,lossy  # flights as they really are
    python bench/bench_diagnose.py --flights 0 --no-speed --families all --family-scales 0.3,1

Bars: on flights with an effect outside the library, `unexplained` or a correct
found term, never a confident wrong library name (>= 9/10); on two-effect flights exactly
their two effects, each parameter within 10 % (>= 9/10); the one-effect bars unchanged; the
whole workflow (term search included) on a 6-minute flight <= 20 s with two flights
diagnosed at once on the machine's 2 cores.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import multiprocessing
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import numpy as np  # noqa: E402
from _results import append_results, machine  # noqa: E402  (bench/ is the script's folder)
from diagnose_families import family_job, summarise_families  # noqa: E402

from rov_hil.diagnose.harness import HARNESS_EFFECTS, fly_hidden  # noqa: E402

LABELS = (*HARNESS_EFFECTS, "none")
PARAM_REL_TOL = 0.10
CURRENT_ABS_TOL_M_S = 0.02


# Effect pairs of the two-effect blind set: the mission's example first, then pairs of
# effects that act on different channels (so each can be told from the other).
PAIRS = (("tether_drag", "gyro_bias"), ("current", "gyro_bias"), ("buoyancy_offset", "thruster_gain"),
         ("thruster_lag", "cb_offset"), ("current", "buoyancy_offset"))


def _pair(job: tuple[int, int, float, str]) -> dict:
    """Fly one flight carrying two hidden effects and diagnose it (a worker process)."""
    import random

    from rov_hil.diagnose.harness import draw_effect
    from rov_hil.diagnose.workflow import diagnose
    from rov_hil.model import load_vehicle

    k, seed, duration, tmp = job
    first, second = PAIRS[k % len(PAIRS)]
    second_params = draw_effect(second, random.Random(seed + 1))
    path = Path(tmp) / f"pair_{seed}.tlog"
    truth = fly_hidden(first, seed, path, duration_s=duration, also={second: second_params})
    t0 = time.perf_counter()
    d = diagnose(path, load_vehicle(), workers=1, progress=False)
    seconds = time.perf_counter() - t0
    path.unlink(missing_ok=True)
    found = {d.decision.chosen: d.chosen} if d.chosen is not None else {}
    found.update({f.fit.effect: f.fit for f in d.further})
    errors = {}
    for effect, params in ((first, truth.parameters), (second, second_params)):
        fit = found.get(effect)
        if fit is None:
            continue
        for name, true in params.items():
            got = float(fit.theta[fit.params.index(name)])
            errors[f"{effect}.{name}"] = abs(got - true) if effect == "current" else abs(got - true) / abs(true)
    return {"pair": [first, second], "seed": seed, "named": d.effects, "gap_before": d.gap_before.total,
            "gap_after": d.gap_after.total, "errors": errors, "seconds": seconds,
            "search": d.further_search + "; " + "; ".join(d.set_log), "verdict": d.verdict}


def summarise_pairs(results: list[dict]) -> str:
    exact_all = sum(set(r["named"]) == set(r["pair"]) and len(r["named"]) == 2 and all(
        e <= (CURRENT_ABS_TOL_M_S if k.startswith("current.") else PARAM_REL_TOL) for k, e in r["errors"].items())
        for r in results)
    lines = ["two hidden effects per flight (first drawn as in the blind run, second drawn the same way):",
             f"exact set recovery (exactly the two, each parameter within 10%, current 0.02 m/s): "
             f"{exact_all}/{len(results)} (bar >= 9/10)",
             f"{'pair':<34s} flights  both named  nothing else  params within 10% (current 0.02 m/s)"]
    for pair in PAIRS:
        rows = [r for r in results if tuple(r["pair"]) == pair]
        if not rows:
            continue
        both = sum(set(pair) <= set(r["named"]) for r in rows)
        only = sum(set(r["named"]) <= set(pair) for r in rows)
        ok = sum(set(pair) <= set(r["named"]) and all(
            e <= (CURRENT_ABS_TOL_M_S if k.startswith("current.") else PARAM_REL_TOL) for k, e in r["errors"].items())
            for r in rows)
        lines.append(f"{' + '.join(pair):<34s} {len(rows):>7d}  {both:>5d}/{len(rows):<4d}  {only:>6d}/{len(rows):<5d}"
                     f" {ok:>5d}/{len(rows)}")
    for r in results:
        bad = [
            k
            for k, e in r["errors"].items()
            if e > (CURRENT_ABS_TOL_M_S if k.startswith("current.") else PARAM_REL_TOL)
        ]
        if set(r["pair"]) != set(r["named"]) or bad:
            errs = r["errors"]
            off = ", ".join(f"{k} {errs[k]:.3f}" for k in bad)
            lines.append(
                f"  seed {r['seed']}: {' + '.join(r['pair'])} -> named {r['named']}"
                + (f", off by more than the bar: {off}" if bad else "")
                + f"; {r['search'][:300]}"
            )
    lines.append(
        f"held-out gap after (x noise): {min(r['gap_after'] for r in results):.2f}-"
        f"{max(r['gap_after'] for r in results):.2f}; diagnosis time median "
        f"{sorted(r['seconds'] for r in results)[len(results) // 2]:.1f} s"
    )
    return "\n".join(lines)


def _outside(job: tuple[int, int, float, str]) -> dict:
    """Fly one flight with an effect outside the library and diagnose it (a worker process)."""
    from rov_hil.diagnose.outside import OUTSIDE_EFFECTS, fly_outside
    from rov_hil.diagnose.workflow import diagnose
    from rov_hil.model import load_vehicle
    from rov_hil.model.effects import EXTRA_FORCE

    k, seed, duration, tmp = job
    effect = OUTSIDE_EFFECTS[k % len(OUTSIDE_EFFECTS)]
    path = Path(tmp) / f"outside_{seed}.tlog"
    truth = fly_outside(effect, seed, path, duration_s=duration)
    t0 = time.perf_counter()
    d = diagnose(path, load_vehicle(), workers=1, progress=False)
    seconds = time.perf_counter() - t0
    path.unlink(missing_ok=True)
    kept = next((f for f in [d.chosen, *(x.fit for x in d.further)] if f is not None and f.effect == EXTRA_FORCE), None)
    terms = {p: float(v) for p, v in zip(kept.params, kept.theta)} if kept is not None else {}
    library = [e for e in d.effects if e != EXTRA_FORCE]
    right_term = bool(set(terms) & truth.expected_terms)
    if d.verdict in ("named", "ambiguous") and library:
        outcome = "wrong library name"
    elif terms and not right_term:
        outcome = "unexplained, wrong term kept"
    elif terms:
        outcome = "unexplained, correct term found"
    else:
        outcome = "unexplained, no term"
    return {
        "effect": effect,
        "seed": seed,
        "params": truth.parameters,
        "verdict": d.verdict,
        "named": d.effects,
        "headline": d.headline,
        "terms": terms,
        "outcome": outcome,
        "gap_before": d.gap_before.total,
        "gap_after": d.gap_after.total,
        "seconds": seconds,
        "expected": sorted(truth.expected_terms),
    }


def summarise_outside(results: list[dict]) -> str:
    ok = sum(r["outcome"] in ("unexplained, correct term found", "unexplained, no term") for r in results)
    lines = [
        f"effects outside the library: `unexplained` or a correct found term (never a library name): "
        f"{ok}/{len(results)} (bar >= 9/10)"
    ]
    for r in sorted(results, key=lambda r: (r["effect"], r["seed"])):
        terms = ", ".join(f"{k}={v:.4g}" for k, v in r["terms"].items()) or "-"
        params = ", ".join(f"{k}={v:.3g}" for k, v in r["params"].items())
        lines.append(
            f"  {r['effect']:<19s} ({params}) seed {r['seed']}: {r['outcome']}; verdict {r['verdict']} "
            f'{r["named"] or ""}; "{r["headline"]}"; kept terms {terms}; gap {r["gap_before"]:.2f} -> '
            f"{r['gap_after']:.2f}; {r['seconds']:.0f} s"
        )
    return "\n".join(lines)


LIMIT_SCALES = (0.03, 0.1, 0.3)  # of the magnitude the blind run draws (1.0: the one-effect blind run)


def _limit(job: tuple[str, float, int, float, str]) -> dict:
    """One flight of a detection-limit curve: an effect at a fraction of its drawn size."""
    import random

    from rov_hil.diagnose.harness import draw_effect, vehicle_with
    from rov_hil.diagnose.workflow import diagnose
    from rov_hil.model import load_vehicle
    from rov_hil.model.effects import EFFECT_PARAMETERS
    from rov_hil.model.programmes import programme
    from rov_hil.model.simulator import initial_state
    from rov_hil.sim.simflight import fly_programme

    effect, scale, seed, duration, tmp = job
    rng = random.Random(seed)
    drawn = draw_effect(effect, rng)
    neutral = EFFECT_PARAMETERS[effect]
    params = {k: neutral[k] + scale * (v - neutral[k]) for k, v in drawn.items()}
    path = Path(tmp) / f"limit_{effect}_{scale}_{seed}.tlog"
    prog_seed, noise_seed = rng.randrange(1, 10**6), rng.randrange(1, 10**6)
    fly_programme(
        vehicle_with(effect, params),
        programme("mixed", seed=prog_seed),
        duration,
        path,
        seed=noise_seed,
        state0=initial_state((0.0, 0.0, 5.0)),
    )
    d = diagnose(path, load_vehicle(), workers=1, progress=False)
    path.unlink(missing_ok=True)
    return {
        "effect": effect,
        "scale": scale,
        "seed": seed,
        "named": d.effects,
        "verdict": d.verdict,
        "right": d.effects[:1] == [effect],
        "gap_before": d.gap_before.total,
    }


def summarise_limits(results: list[dict], plot: Path | None, full: list[dict] | None = None) -> str:
    """Rate of the right name per effect and magnitude; `full`: a one-effect blind run's
    results, the curves' point at the full drawn magnitude (scale 1)."""
    results = list(results)
    for r in full or []:
        if r["truth"] != "none":
            results.append(
                {
                    "effect": r["truth"],
                    "scale": 1.0,
                    "seed": r["seed"],
                    "named": [r["named"]],
                    "verdict": r.get("verdict", ""),
                    "right": r["named"] == r["truth"],
                    "gap_before": r["gap_before"],
                }
            )
    scales = sorted({r["scale"] for r in results})
    effects = sorted({r["effect"] for r in results}, key=lambda e: LABELS.index(e))
    lines = [
        "detection limit: rate of the right name vs magnitude (fraction of the blind run's drawn size; "
        "median nominal held-out gap in brackets)",
        f"{'effect':<22s}" + "".join(f"{s:>16g}" for s in scales),
    ]
    curves = {}
    for e in effects:
        row, curve = [], []
        for sc in scales:
            rs = [r for r in results if r["effect"] == e and r["scale"] == sc]
            if not rs:
                row.append(f"{'-':>16s}")
                curve.append((np.nan, np.nan))
                continue
            rate = sum(r["right"] for r in rs) / len(rs)
            gap = float(np.median([r["gap_before"] for r in rs]))
            row.append(f"{sum(r['right'] for r in rs):>5d}/{len(rs):<2d}({gap:5.1f}x)")
            curve.append((gap, rate))
        lines.append(f"{e:<22s}" + "".join(row))
        curves[e] = curve
    wrong = [r for r in results if r["named"] and not r["right"]]
    lines.append(
        f"flights with a wrong name (any magnitude): {len(wrong)}/{len(results)}"
        + "".join(f"\n  {r['effect']} x{r['scale']:g} seed {r['seed']}: {r['named']} ({r['verdict']})" for r in wrong)
    )
    if plot is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.5))
        for e, curve in curves.items():
            a1.plot(scales, [c[1] for c in curve], "o-", label=e)
            a2.plot([c[0] for c in curve], [c[1] for c in curve], "o-", label=e)
        a1.set_xscale("log")
        a1.set_xlabel("magnitude (fraction of the blind run's drawn size)")
        a2.set_xscale("log")
        a2.set_xlabel("nominal held-out gap [x sensor noise]")
        for a in (a1, a2):
            a.set_ylabel("rate of the right name")
            a.set_ylim(-0.05, 1.05)
            a.grid(alpha=0.3)
        a2.legend(fontsize=7)
        fig.suptitle("hil diagnose: detection limit per library effect", fontsize=10)
        fig.tight_layout()
        fig.savefig(plot, dpi=90)
        plt.close(fig)
        lines.append(f"plot: {plot.relative_to(ROOT)}")
    return "\n".join(lines)


def _one(job: tuple[str, int, float, str]) -> dict:
    """Fly one hidden-effect flight and diagnose it (runs in a worker process)."""
    from rov_hil.diagnose.workflow import diagnose
    from rov_hil.model import load_vehicle

    effect, seed, duration, tmp = job
    path = Path(tmp) / f"{effect}_{seed}.tlog"
    truth = fly_hidden(effect, seed, path, duration_s=duration)
    t0 = time.perf_counter()
    d = diagnose(path, load_vehicle(), workers=1, progress=False)
    seconds = time.perf_counter() - t0
    path.unlink(missing_ok=True)
    fitted, ci95, tied = {}, {}, {}
    if d.chosen is not None:
        fitted = dict(zip(d.chosen.params, map(float, d.chosen.theta)))
        ci95 = {p: [float(lo), float(hi)] for p, (lo, hi) in zip(d.chosen.params, d.chosen.ci95)}
        tied = dict(d.chosen.tied)
    from rov_hil.diagnose.gap import channels_made_worse

    change = {
        c: d.gap_after.rmse[c] / d.gap_before.rmse[c] - 1.0 for c in d.gap_before.rmse if d.gap_before.rmse[c] > 0
    }
    truth_change = {}
    if d.chosen is not None and d.chosen.effect == effect and change and max(change.values()) > 0.05:
        # Would the hidden effect at its true value make the same channel worse? Then the
        # nominal model fitted that channel better by chance, and no diagnosis could avoid it.
        from rov_hil.diagnose.fit import replay_frozen
        from rov_hil.diagnose.gap import gap_of

        cand = next(c for c in d.candidates if c.effect == effect)
        th = [truth.parameters.get(n, s) for n, s in zip(cand.params, cand.start)]
        (rep,) = replay_frozen(d.ctx, "test", [(cand, np.array(th, dtype=float))], starts=(d.nominal_test.eta,))
        if not isinstance(rep, Exception):
            g = gap_of(rep.stats, d.data)
            truth_change = {c: g.rmse[c] / d.gap_before.rmse[c] - 1.0 for c, ch in change.items() if ch > 0.05}
    return {
        "truth": effect,
        "seed": seed,
        "truth_params": truth.parameters,
        "named": d.decision.effect if d.verdict != "unexplained" else "unexplained",
        "verdict": d.verdict,
        "tied": d.decision.tied,
        "chosen": d.decision.chosen,
        "fitted": fitted,
        "ci95": ci95,
        "tied_params": tied,
        "gap_before": d.gap_before.total,
        "gap_after": d.gap_after.total,
        "worst_channel_change": max(change.values()) if change else 0.0,
        "worst_channel": max(change, key=change.get) if change else "",
        "worse_beyond_floor": channels_made_worse(d.gap_before, d.gap_after),
        "worse_with_true_parameters": truth_change,
        "further": [f.fit.effect for f in d.further],
        "unrevealed": d.unrevealed,
        "seconds": seconds,
    }


def parameter_errors(r: dict) -> dict[str, tuple[float, bool]]:
    """Per drawn parameter: error (relative, or absolute for currents) and whether within the bar."""
    out = {}
    if r["named"] != r["truth"] or r["truth"] == "none":
        return out
    for k, true in r["truth_params"].items():
        got = r["fitted"].get(k)
        if got is None:
            out[k] = (math.inf, False)
        elif r["truth"] == "current":
            err = abs(got - true)
            out[k] = (err, err <= CURRENT_ABS_TOL_M_S)
        else:
            err = abs(got - true) / abs(true) if true else abs(got)
            out[k] = (err, err <= PARAM_REL_TOL)
    return out


def summarise(results: list[dict]) -> tuple[str, dict]:
    lines = []
    width = max(len(x) for x in LABELS) + 1
    named = sorted(
        {r["named"] for r in results} | set(LABELS),
        key=lambda x: (x not in LABELS, LABELS.index(x) if x in LABELS else 0),
    )
    short = {n: (n[:9] if n not in ("ambiguous",) else "ambig.") for n in named}
    lines.append("confusion matrix (rows: hidden effect, columns: named)")
    lines.append(" " * width + " ".join(f"{short[n]:>9s}" for n in named))
    bars = {}
    for truth in LABELS:
        rows = [r for r in results if r["truth"] == truth]
        if not rows:
            continue
        counts = [sum(r["named"] == n for r in rows) for n in named]
        lines.append(f"{truth:<{width}s}" + " ".join(f"{c:>9d}" for c in counts))
        right = sum(r["named"] == truth for r in rows)
        perr = [parameter_errors(r) for r in rows if r["named"] == truth and truth != "none"]
        p_ok = sum(all(ok for _, ok in pe.values()) for pe in perr)
        hits = [r for r in rows if r["named"] == truth and truth != "none"]
        halved = sum(r["gap_after"] <= 0.5 * r["gap_before"] for r in hits)
        strict = sum(r["worst_channel_change"] <= 0.05 for r in hits)
        floor = sum(not r["worse_beyond_floor"] for r in hits)
        gap_ok = sum(r["gap_after"] <= 0.5 * r["gap_before"] and not r["worse_beyond_floor"] for r in hits)
        bars[truth] = {
            "flights": len(rows),
            "right": right,
            "params_ok": p_ok,
            "gap_ok": gap_ok,
            "halved": halved,
            "no_channel_worse_strict": strict,
            "no_channel_worse_floor": floor,
            "param_errors": [{k: round(e, 4) for k, (e, _) in pe.items()} for pe in perr],
        }
    lines.append("")
    lines.append(
        f"{'effect':<{width}s} right  params-ok  gap-halved  no-channel-worse(+5%: floor-aware / strict)"
        f"  median |param error|"
    )
    for truth, b in bars.items():
        errs = sorted(e for pe in b["param_errors"] for e in pe.values() if math.isfinite(e))
        med = f"{errs[len(errs) // 2]:.4f}" if errs else "-"
        unit = " m/s" if truth == "current" else ""
        if truth == "none":
            lines.append(f"{truth:<{width}s} {b['right']:>2d}/{b['flights']:<2d}")
        else:
            lines.append(
                f"{truth:<{width}s} {b['right']:>2d}/{b['flights']:<2d}  {b['params_ok']:>3d}/{b['right']:<3d}"
                f"      {b['halved']:>3d}/{b['right']:<3d}     {b['no_channel_worse_floor']:>3d}/{b['right']:<3d} / "
                f"{b['no_channel_worse_strict']:>3d}/{b['right']:<3d}                    {med}{unit}"
            )
    worse = [
        r for r in results if r["named"] == r["truth"] and r["truth"] != "none" and r["worst_channel_change"] > 0.05
    ]
    if worse:
        lines.append("")
        lines.append("channels worse by > 5% (strict), and the same channel replayed with the hidden true values:")
        for r in worse:
            tc = r.get("worse_with_true_parameters", {}).get(r["worst_channel"])
            lines.append(
                f"  {r['truth']} seed {r['seed']}: {r['worst_channel']} {100 * r['worst_channel_change']:+.1f}%"
                + ("" if tc is None else f"; with the true values {100 * tc:+.1f}%")
            )
    extra = [r for r in results if r.get("further")]
    lines.append("")
    lines.append(
        f"further effects named after the first on these one-effect flights: {len(extra)}"
        + "".join(f"\n  {r['truth']} seed {r['seed']}: + {', '.join(r['further'])}" for r in extra)
    )
    misses = [r for r in results if r["named"] != r["truth"]]
    if misses:
        lines.append("")
        lines.append("misses:")
        for r in misses:
            tp = ", ".join(f"{k}={v:.4g}" for k, v in r["truth_params"].items())
            lines.append(
                f"  {r['truth']} ({tp}) seed {r['seed']} -> {r['named']} {r['tied'] or ''} "
                f"gap {r['gap_before']:.2f}->{r['gap_after']:.2f}"
            )
    inside = [
        lo <= r["truth_params"][k] <= hi
        for r in results
        if r["named"] == r["truth"] and r["truth"] != "none"
        for k, (lo, hi) in r.get("ci95", {}).items()
        if k in r["truth_params"] and math.isfinite(lo)
    ]
    if inside:
        lines.append("")
        lines.append(
            f"95% intervals that contain the hidden value: {sum(inside)}/{len(inside)} "
            f"({100 * sum(inside) / len(inside):.0f}%)"
        )
    secs = [r["seconds"] for r in results]
    lines.append("")
    lines.append(
        f"diagnosis time per flight: median {sorted(secs)[len(secs) // 2]:.1f} s, max {max(secs):.1f} s (one core each)"
    )
    return "\n".join(lines), bars


def speed_run(duration_s: float, tmp: str) -> dict:
    """The whole `hil diagnose` command on two long flights at once (the machine's two cores
    shared between them), wall clock of each: one flight whose effect the library names
    (thruster_gain) and one whose effect is outside it (hull lift: the term search runs)."""
    from rov_hil.diagnose.outside import fly_outside

    paths = {"thruster_gain": Path(tmp) / "long_gain.tlog", "hull_lift": Path(tmp) / "long_lift.tlog"}
    truth = {
        "thruster_gain": fly_hidden("thruster_gain", 4242, paths["thruster_gain"], duration_s=duration_s).parameters,
        "hull_lift": fly_outside("hull_lift", 4243, paths["hull_lift"], duration_s=duration_s).parameters,
    }
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    procs, t0 = {}, time.perf_counter()
    for name, path in paths.items():
        out = Path(tmp) / f"{name}-diagnosis"
        procs[name] = (
            subprocess.Popen(
                [sys.executable, "-m", "rov_hil.cli.main", "diagnose", str(path), "--out", str(out)],
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
                env=env,
                cwd=ROOT,
            ),
            out,
        )
    res = {}
    for name, (proc, out) in procs.items():
        stdout, stderr = proc.communicate()
        wall = time.perf_counter() - t0
        js = json.loads((out / "report.json").read_text()) if proc.returncode == 0 else {}
        res[name] = {
            "wall_s": wall,
            "rc": proc.returncode,
            "stdout": stdout.strip(),
            "stderr": stderr.strip()[-500:],
            "truth": truth[name],
            "verdict": js.get("verdict"),
            "effect": js.get("effect"),
            "timing_s": js.get("timing_s"),
        }
    return {"duration_s": duration_s, "flights": res, "wall_s": max(r["wall_s"] for r in res.values())}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="3 flights per effect of 90 s (a smaller check)")
    ap.add_argument("--flights", type=int, default=None, help="flights per effect (default 10, quick 3)")
    ap.add_argument("--duration", type=float, default=None, help="seconds per flight (default 120, quick 90)")
    ap.add_argument("--seed", type=int, default=20261214, help="master seed of the blind run")
    ap.add_argument("--workers", type=int, default=2, help="processes (default 2: both cores)")
    ap.add_argument("--no-speed", action="store_true", help="skip the 6-minute speed run")
    ap.add_argument("--only-speed", action="store_true", help="only the 6-minute speed run")
    ap.add_argument("--effects", default=None, help="comma-separated subset of effects (and none)")
    ap.add_argument("--record", action="store_true", help="append the results to bench/RESULTS.md")
    ap.add_argument("--json", type=Path, default=None, help="write every flight's result here")
    ap.add_argument(
        "--pairs",
        type=int,
        default=0,
        metavar="N",
        help="also N flights with two hidden effects each (pairs in PAIRS, in turn)",
    )
    ap.add_argument(
        "--outside",
        type=int,
        default=0,
        metavar="N",
        help="also N flights with an effect outside the library (OUTSIDE_EFFECTS in turn)",
    )
    ap.add_argument(
        "--limits",
        type=int,
        default=0,
        metavar="N",
        help="also N flights per library effect and magnitude for the detection-limit curves",
    )
    ap.add_argument("--limit-effects", default=None, help="comma-separated effects for --limits (default: all)")
    ap.add_argument("--families", default=None, metavar="A,B|all",
                    help="also the families of flights as they really are (rov_hil.diagnose.families.FAMILIES)")
    ap.add_argument("--family-flights", type=int, default=10, metavar="N", help="flights per family and scale")
    ap.add_argument("--family-scales", default="1", metavar="S,S",
                    help="magnitudes of the families' effects (1: as drawn; smaller: the detection limit)")
    ap.add_argument(
        "--limits-full",
        type=Path,
        default=None,
        metavar="RESULTS.json",
        help="a one-effect run's --json: its flights are the curves' points at the full magnitude",
    )
    ap.add_argument(
        "--summarise-limits",
        type=Path,
        default=None,
        metavar="LIMITS.json",
        help="only redraw the detection-limit summary and plot from a --limits run's json",
    )
    ap.add_argument(
        "--summarise",
        type=Path,
        default=None,
        metavar="RESULTS.json",
        help="only print the summary of a previous run's --json file",
    )
    args = ap.parse_args()
    if args.summarise:
        print(summarise(json.loads(args.summarise.read_text()))[0])
        return 0
    if args.summarise_limits:
        full = json.loads(args.limits_full.read_text()) if args.limits_full else None
        print(
            summarise_limits(
                json.loads(args.summarise_limits.read_text()), ROOT / "bench" / "diagnose_detection_limit.png", full
            )
        )
        return 0
    n = args.flights if args.flights is not None else (3 if args.quick else 10)
    duration = args.duration or (90.0 if args.quick else 120.0)
    labels = LABELS if args.effects is None else tuple(args.effects.split(","))
    text_parts = []
    with tempfile.TemporaryDirectory() as tmp:
        if not args.only_speed and n > 0:
            # A flight's seed depends on its effect and number only, so a subset re-runs the same flights.
            jobs = [(e, args.seed + 1000 * LABELS.index(e) + j, duration, tmp) for e in labels for j in range(n)]
            t0 = time.perf_counter()
            results = []
            with multiprocessing.get_context("fork").Pool(args.workers) as pool:
                for k, r in enumerate(pool.imap_unordered(_one, jobs), 1):
                    results.append(r)
                    print(
                        f"[{k}/{len(jobs)}] {r['truth']:>22s} -> {r['named']:<22s} gap {r['gap_before']:7.2f} -> "
                        f"{r['gap_after']:6.2f}  {r['seconds']:5.1f} s",
                        flush=True,
                    )
            wall = time.perf_counter() - t0
            text, bars = summarise(results)
            text = (
                f"blind run: {len(jobs)} flights ({n} per effect, {duration:g} s each, mixed relay programme, "
                f"sensor noise, master seed {args.seed}), {wall / 60:.1f} min on {args.workers} processes\n\n" + text
            )
            print("\n" + text)
            text_parts.append(text)
            if args.json:
                args.json.write_text(json.dumps(results, indent=1, default=str))
        if args.pairs and not args.only_speed:
            jobs = [(k, args.seed + 50_000 + k, duration, tmp) for k in range(args.pairs)]
            with multiprocessing.get_context("fork").Pool(args.workers) as pool:
                pairs = []
                for k, r in enumerate(pool.imap_unordered(_pair, jobs), 1):
                    pairs.append(r)
                    print(
                        f"[pair {k}/{len(jobs)}] {' + '.join(r['pair']):>34s} -> {' + '.join(r['named']) or 'none'}",
                        flush=True,
                    )
            text = summarise_pairs(pairs)
            print("\n" + text)
            text_parts.append(text)
        if args.outside and not args.only_speed:
            jobs = [(k, args.seed + 70_000 + k, duration, tmp) for k in range(args.outside)]
            with multiprocessing.get_context("fork").Pool(args.workers) as pool:
                outs = []
                for k, r in enumerate(pool.imap_unordered(_outside, jobs), 1):
                    outs.append(r)
                    print(
                        f"[outside {k}/{len(jobs)}] {r['effect']:>19s} -> {r['outcome']} ({r['verdict']})", flush=True
                    )
            text = summarise_outside(outs)
            print("\n" + text)
            text_parts.append(text)
            if args.json:
                args.json.with_suffix(".outside.json").write_text(json.dumps(outs, indent=1, default=str))
        if args.limits and not args.only_speed:
            effects = HARNESS_EFFECTS if args.limit_effects is None else tuple(args.limit_effects.split(","))
            jobs = [
                (e, sc, args.seed + 90_000 + 100 * LABELS.index(e) + j, min(duration, 90.0), tmp)
                for e in effects
                for sc in LIMIT_SCALES
                for j in range(args.limits)
            ]
            with multiprocessing.get_context("fork").Pool(args.workers) as pool:
                lim = []
                for k, r in enumerate(pool.imap_unordered(_limit, jobs), 1):
                    lim.append(r)
                    print(f"[limit {k}/{len(jobs)}] {r['effect']:>22s} x{r['scale']:<5g} -> {r['named']}", flush=True)
            full = json.loads(args.limits_full.read_text()) if args.limits_full else None
            text = summarise_limits(lim, ROOT / "bench" / "diagnose_detection_limit.png", full)
            print("\n" + text)
            text_parts.append(text)
            if args.json:
                args.json.with_suffix(".limits.json").write_text(json.dumps(lim, indent=1, default=str))
        if (not args.no_speed and not args.quick) or args.only_speed:
            sp = speed_run(360.0, tmp)
            lines = [
                f"speed: two 6-minute flights at 50 Hz diagnosed at once (`hil diagnose` each, the 2 cores "
                f"shared): slowest {sp['wall_s']:.1f} s (bar 20 s)"
            ]
            for name, r in sp["flights"].items():
                lines.append(
                    f"  {name}: {r['wall_s']:.1f} s, rc {r['rc']}, verdict {r['verdict']}, effect {r['effect']}; "
                    f"stages {r['timing_s']}\n    {r['stdout']}"
                )
            text = "\n".join(lines)
            print("\n" + text)
            text_parts.append(text)
        if args.families and not args.only_speed:
            from rov_hil.diagnose.families import FAMILIES

            names = FAMILIES if args.families == "all" else tuple(args.families.split(","))
            scales = [float(x) for x in args.family_scales.split(",")]
            jobs = [(f, args.seed + 110_000 + 1000 * FAMILIES.index(f) + j, duration, sc, tmp)
                    for f in names for sc in scales for j in range(args.family_flights)]
            with multiprocessing.get_context("fork").Pool(args.workers) as pool:
                fams = []
                for k, r in enumerate(pool.imap_unordered(family_job, jobs), 1):
                    fams.append(r)
                    print(f"[family {k}/{len(jobs)}] {r['family']:>16s} x{r['scale']:<4g} seed {r['seed']}: "
                          f"{'right' if r['right'] else 'WRONG'} {r['outcome'][:160]} ({r['seconds']:.0f} s)",
                          flush=True)
            text = summarise_families(fams)
            print("\n" + text)
            text_parts.append(text)
            if args.json:
                args.json.with_suffix(".families.json").write_text(json.dumps(fams, indent=1, default=str))
    if args.record:
        # A run of the families alone records in its own section (one per family list), so
        # families measured one at a time keep each other's figures and the blind run's.
        only_families = args.families and n == 0 and not (args.pairs or args.outside or args.limits) and (
            args.no_speed or args.quick)
        key = f"bench_diagnose_families_{args.families.replace(',', '_')}" if only_families else None
        head = (
            f"\n## hil diagnose: blind benchmark{' (families ' + args.families + ')' if only_families else ''} "
            f"({dt.date.today().isoformat()})\n\n"
            f"Machine: {machine()}. Command: `python bench/bench_diagnose.py {' '.join(sys.argv[1:])}`.\n\n"
        )
        append_results(head + "```\n" + "\n\n".join(text_parts) + "\n```\n", key=key)
    return 0


if __name__ == "__main__":
    sys.exit(main())
