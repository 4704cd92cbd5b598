"""The tune's report beside the parameter file: NAME.report.md, NAME.report.json, NAME.tradeoff.png.

Each task before and after on the check draws (draws the search never flew), the
tracking-against-wear trade-off of every candidate with the chosen point marked, and each
parameter's old and new value with its sensitivity (the tracking and the relay operations one
step up and one step down from the chosen value).
"""

from __future__ import annotations

import json
import math
from datetime import datetime
from pathlib import Path

from rov_hil.files import StagedFile, write_atomic
from rov_hil.tune.flights import TASKS
from rov_hil.tune.objective import Score, pareto
from rov_hil.tune.paramfile import format_value
from rov_hil.tune.search import TuneResult


def report_paths(params_path: str | Path) -> dict[str, Path]:
    p = Path(params_path)
    stem = p.with_suffix("")
    return {"md": Path(f"{stem}.report.md"), "json": Path(f"{stem}.report.json"),
            "png": Path(f"{stem}.tradeoff.png")}


def _num(v: float) -> float | None:
    return None if v is None or not math.isfinite(v) else round(float(v), 6)


def _score(s: Score | None) -> dict | None:
    if s is None:
        return None
    return {k: (_num(v) if isinstance(v, float) else v) for k, v in s.as_json().items()}


def as_json(result: TuneResult, values: dict[str, float], *, vehicle_name: str, vehicle_file: str,
            params_file: str, diagnosis: str | None) -> dict:
    tasks = []
    for t in result.tasks:
        tasks.append({
            "task": t.task, "words": TASKS[t.task].words, "unit": TASKS[t.task].unit,
            "parameters": [{"name": d.name, "unit": d.unit, "old": _num(t.start[d.name]),
                            "new": _num(t.chosen.values[d.name]), "search_range": [d.lo, d.hi],
                            "scale": "switch" if d.switch else ("log" if d.log else "linear"),
                            "sensitivity": next((_sens(s) for s in t.sensitivity if s["parameter"] == d.name), None)}
                           for d in t.dimensions],
            "before": _score(t.before), "after": _score(t.after),
            "before_flights": [f.as_json() for f in t.before_flights],
            "after_flights": [f.as_json() for f in t.after_flights],
            "chosen": {"generation": t.chosen.generation, "search_score": _score(t.chosen.score)},
            # the check draws did not confirm the search's choice (its check: "tuned"); the start kept
            "kept_start": t.kept_start, "tuned": _score(t.tuned) if t.tuned is not None else None,
            "best_by_generation": [_num(b) for b in t.best_by_generation],
            "candidates": [{"generation": c.generation, "score": _score(c.score),
                            "values": {d.name: _num(c.values[d.name]) for d in t.dimensions}} for c in t.candidates],
            "pareto": [i for i, c in enumerate(t.candidates)
                       if c.key in set(pareto([(c.key, c.score) for c in t.candidates]))],
        })
    s = result.settings
    return {
        "vehicle": vehicle_name, "vehicle_file": vehicle_file, "params_file": params_file, "diagnosis": diagnosis,
        "written": datetime.now().isoformat(timespec="seconds"),
        "objective": "mean tracking error over the draws; in every draw the busiest relay at most "
                     f"{s.budget_share:.0%} of its allowed rate (the vehicle file's relay budget), all relays within "
                     "the task's operations a minute (" + ", ".join(_cap_words(t, s.ops_cap(t)) for t in s.tasks)
                     + ") and the task ended; "
                     f"chosen: the fewest relay operations within {s.tolerance:.0%} of the best tracking",
        "settings": {"tasks": list(s.tasks), "draws": s.draws, "check_draws": s.check_draws,
                     "current_max_m_s": s.current_max_m_s, "generations": s.generations, "population": s.population,
                     "seed": s.seed, "sigma0": s.sigma0, "tolerance": s.tolerance, "budget_share": s.budget_share,
                     "ops_max_per_min": {t: _num(s.ops_cap(t)) for t in s.tasks}},
        "search_draws": [d.words() for d in result.search_draws],
        "check_draws": [d.words() for d in result.check_draws],
        "tasks": tasks,
        "parameters": {k: format_value(v) for k, v in values.items()},  # what the file says
        "timing": {"wall_s": _num(result.wall_s), "flights_flown": result.flights_flown,
                   "flights_from_journal": result.flights_reused, "cpu_s_in_flights": _num(result.cpu_s),
                   "cpu_s_per_flight": _num(result.cpu_s / result.flights_flown) if result.flights_flown else None,
                   "evaluator": result.evaluator, "workers": result.workers},
    }


def _cap_words(task: str, cap: float) -> str:
    return f"{task} {cap:.0f}" if math.isfinite(cap) else f"{task} no cap"


def _sens(s: dict) -> dict:
    return {k: (_num(v) if isinstance(v, float) else v) for k, v in s.items() if k != "parameter"}


def write_report(result: TuneResult, values: dict[str, float], params_path: str | Path, *, vehicle_name: str,
                 vehicle_file: str, diagnosis: str | None = None) -> dict:
    paths = report_paths(params_path)
    js = as_json(result, values, vehicle_name=vehicle_name, vehicle_file=vehicle_file, params_file=str(params_path),
                 diagnosis=diagnosis)
    plot_tradeoff(result, paths["png"])
    write_atomic(paths["json"], json.dumps(js, indent=1) + "\n")
    write_atomic(paths["md"], markdown(js, paths["png"].name))
    return js


def _fmt(v: float | None, unit: str = "") -> str:
    if v is None:
        return "-"
    return f"{v:.3g}{(' ' + unit) if unit else ''}"


def markdown(js: dict, png_name: str) -> str:
    out = [f"# hil tune: {js['vehicle']}", "",
           f"Vehicle file `{js['vehicle_file']}`" + (f", diagnosis `{js['diagnosis']}`" if js["diagnosis"] else "")
           + f"; parameters `{js['params_file']}`; {js['written']}.", "",
           f"Objective: {js['objective']}.", "",
           f"Search draws ({len(js['search_draws'])}, every candidate flies each): " + "; ".join(js["search_draws"]),
           "", f"Check draws ({len(js['check_draws'])}, never seen by the search): " + "; ".join(js["check_draws"]), "",
           "## Each task before and after (check draws)", "",
           "| task | tracking before | after | worst before | worst after | relay ops/min before | after "
           "| budget use before | after |",
           "|---|---|---|---|---|---|---|---|---|"]
    for t in js["tasks"]:
        b, a, u = t["before"], t["after"], t["unit"]
        out.append(f"| {t['task']} | {_fmt(b['tracking_mean'], u)} | {_fmt(a['tracking_mean'], u)} | "
                   f"{_fmt(b['tracking_worst'], u)} | {_fmt(a['tracking_worst'], u)} | {b['ops_mean']:.0f} | "
                   f"{a['ops_mean']:.0f} | {b['budget_use_worst']:.2f} | {a['budget_use_worst']:.2f} |")
    out += ["", "Budget use: the busiest relay's operations per minute over the rate that lasts the vehicle "
            f"file's target life (1: it lasts exactly that long; a task may use {js['settings']['budget_share']:g}).",
            "",
            "## Tracking against wear", "", f"![trade-off]({png_name})", "",
            "Every candidate the search flew (mean over the search draws), the feasible ones' front, the start "
            "and the chosen point.", "", "## Parameters", "",
            "| task | parameter | old | new | search range | +10 % | -10 % |", "|---|---|---|---|---|---|---|"]
    for t in js["tasks"]:
        u = t["unit"]
        for p in t["parameters"]:
            s = p["sensitivity"]
            up = down = "-"
            if s is not None:
                up = f"{s['tracking_up'] - s['tracking']:+.3g} {u}, {s['ops_up'] - s['ops']:+.0f} ops/min"
                down = f"{s['tracking_down'] - s['tracking']:+.3g} {u}, {s['ops_down'] - s['ops']:+.0f} ops/min"
            out.append(f"| {t['task']} | {p['name']} | {_fmt(p['old'])} | {_fmt(p['new'])} | "
                       f"{p['search_range'][0]:g}-{p['search_range'][1]:g} ({p['scale']}) | {up} | {down} |")
    out += ["", "Sensitivity: the change of the task's tracking and relay operations when the parameter alone is "
            "a tenth higher (+10 %) or lower (-10 %) than chosen (a linear parameter at zero: a tenth of its range "
            "up; a switch: the other way, under +10 %), on the first two search draws.", "", "## The search", ""]
    for t in js["tasks"]:
        if not t["chosen"]["search_score"]["feasible"]:
            out.append(f"- {t['task']}: **no candidate stayed within the budget share in every draw**; the one "
                       "nearest to it that tracks no worse than the start was kept.")
        if t["kept_start"]:
            b, a, u = t["before"], t["tuned"], t["unit"]
            out.append(f"- {t['task']}: **the check draws did not confirm the search's choice** (tracking "
                       f"{_fmt(b['tracking_mean'], u)} -> {_fmt(a['tracking_mean'], u)}, worst "
                       f"{_fmt(b['tracking_worst'], u)} -> {_fmt(a['tracking_worst'], u)}): the start was kept.")
        best = ", ".join(_fmt(b) for b in t["best_by_generation"])
        out.append(f"- {t['task']}: {len(t['candidates'])} candidates; best feasible tracking by generation "
                   f"(start first): {best} {t['unit']}; chosen from generation {t['chosen']['generation']}.")
    tm = js["timing"]
    out += ["", f"{tm['flights_flown']} flights flown, {tm['flights_from_journal']} taken from the journal, "
            f"{_fmt(tm['cpu_s_per_flight'])} s of CPU a flight ({tm['evaluator']}, {tm['workers']} workers), "
            f"{tm['wall_s']:.0f} s in all.", ""]
    return "\n".join(out)


def plot_tradeoff(result: TuneResult, path: str | Path) -> None:
    """Tracking against relay operations per minute, a panel per task."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(result.tasks)
    fig, axes = plt.subplots(1, n, figsize=(5.2 * n, 4.4), squeeze=False)
    for ax, t in zip(axes[0], result.tasks):
        unit = TASKS[t.task].unit
        ok = [c for c in t.candidates if c.score.feasible and math.isfinite(c.score.tracking_mean)]
        bad = [c for c in t.candidates if not c.score.feasible and math.isfinite(c.score.tracking_mean)]
        if bad:
            ax.scatter([c.score.ops_mean for c in bad], [c.score.tracking_mean for c in bad], marker="x",
                       color="0.6", label="over the relay budget")
        if ok:
            ax.scatter([c.score.ops_mean for c in ok], [c.score.tracking_mean for c in ok], s=14,
                       color="tab:blue", alpha=0.6, label="within the budget")
        front = pareto([(c.key, c.score) for c in t.candidates])
        by_key = {c.key: c for c in t.candidates}
        if front:
            ax.plot([by_key[k].score.ops_mean for k in front], [by_key[k].score.tracking_mean for k in front],
                    "-", color="tab:blue", lw=1)
        start = t.candidates[0]
        ax.scatter([start.score.ops_mean], [start.score.tracking_mean], marker="s", s=60, facecolor="none",
                   edgecolor="k", label="start")
        ax.scatter([t.chosen.score.ops_mean], [t.chosen.score.tracking_mean], marker="*", s=220, color="tab:red",
                   label="chosen")
        ax.set_xlabel("relay operations per minute (all six relays)")
        ax.set_ylabel(f"{TASKS[t.task].metric} [{unit}]")
        ax.set_title(t.task)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    try:
        with StagedFile(path) as tmp:
            fig.savefig(tmp, dpi=100)
    finally:
        plt.close(fig)
