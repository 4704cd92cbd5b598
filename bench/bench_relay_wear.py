"""Tracking against relay wear: survey cross-track RMSE and heading-hold RMSE against relay
operations per minute, over a sweep of the switching budget (the target life in flight hours).

Run: python bench/bench_relay_wear.py [--plot docs/relay_tradeoff.png] [--seeds 5,1,2] [--workers 2]
     python bench/bench_relay_wear.py --live 5 [--no-sweep]   # also over the live link, 5 flights each

Conditions as bench/bench_manoeuvres.py: sensor noise on, a 0.1 m/s current from the west
(across the survey lanes). For each target life the vehicle's [relays.budget] is replaced and
the controllers are sized from it (AutopilotParams.for_budget, the relay bank's cycle); the
default budget's point is marked, and so is the controller before the budget ("before": PD
steering through a 50 ms-dwell sigma-delta at a 0.2 s cycle, part-thrust survey legs).
"Switches" are operations of the six physical relays (ENABLE and REVERSE per thruster); the
old figure, thruster level changes, is printed beside them.

--live N flies survey, heading_hold and depth_hold N times each over the live link as
`hil run --sim --speed 5 --script NAME` does (the emulated firmware on a pty, the vehicle file
with the same current in `[effects.current]`, figures from the vehicle's telemetry), one flight
at a time, and prints every flight, the mean and worst, the achieved speed and the load.

The closed loops are the scalar onboard autopilot on the vehicle's own noisy messages, so the
sweep runs as separate flights over a process pool (the vectorised batch in rov_hil.model runs
open-loop programmes; the autopilot is not vectorised).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

LIVES_H = (2.0, 4.0, 7.0, 10.0, 15.0, 25.0, 40.0, 70.0)
DEFAULT = "default"
BEFORE = "before"
BARS = {"survey": (0.15, 300.0), "heading_hold": (3.0, 180.0)}
ERROR_METRIC = {"survey": "cross-track RMSE", "heading_hold": "heading RMSE"}


def _one(job: tuple[str, str, float | None, int]) -> dict:
    name, label, life_h, seed = job
    from rov_hil.control.autopilot import AutopilotParams
    from rov_hil.core.wear import RelayBudget
    from rov_hil.model import load_vehicle
    from rov_hil.sim.manoeuvres import fly_manoeuvre

    v = load_vehicle()
    kw: dict = {}
    if label == BEFORE:
        v = dataclasses.replace(v, relay_budget=RelayBudget(priority="tracking"))
        kw = dict(relay_mode="proportional", relay_cycle_s=0.2,
                  autopilot_params=AutopilotParams(steer_timed=0.0, auto_steer_timed=0.0, auto_full_thrust=0.0,
                                                   depth_deadzone=0.08, heading_kd=0.6))
    elif life_h is not None:
        v = dataclasses.replace(v, relay_budget=dataclasses.replace(v.relay_budget, target_life_h=life_h))
    t0 = time.perf_counter()
    r = fly_manoeuvre(name, v, seed=seed, current_east_m_s=0.1, **kw)
    return {"name": name, "label": label, "life_h": life_h if life_h is not None else v.relay_budget.target_life_h,
            "seed": seed, "error": r.metric(ERROR_METRIC[name]), "ops_min": r.metric("relay switches"),
            "changes_min": r.metric("thruster level changes"), "life": r.wear.min_life_h,
            "wall_s": time.perf_counter() - t0}


def sweep(seeds: list[int], workers: int) -> list[dict]:
    from rov_hil.model import load_vehicle

    default_h = load_vehicle().relay_budget.target_life_h
    jobs = []
    for name in ("survey", "heading_hold"):
        for s in seeds:
            jobs.append((name, BEFORE, None, s))
            for life in sorted(set(LIVES_H) | {default_h}):
                jobs.append((name, DEFAULT if life == default_h else "sweep", life, s))
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(_one, jobs))


LIVE_SPEED = 5.0
LIVE = {"survey": ("cross-track RMSE", "m", 0.15, 300.0), "heading_hold": ("heading RMSE", "deg", 3.0, 180.0),
        "depth_hold": ("depth RMSE", "m", 0.05, 60.0)}


def live_flight(name: str, workdir) -> dict:
    """One flight of a script over the live link, in the bench's cross current."""
    import json
    import os
    from pathlib import Path

    from rov_hil.link.pty_pair import sim_link
    from rov_hil.model import default_vehicle_path
    from rov_hil.sim.scripts import run_script

    workdir = Path(workdir)
    vehicle = workdir / "in_current.toml"
    vehicle.write_text(default_vehicle_path().read_text() + "\n[effects.current]\nnorth_m_s = 0.0\neast_m_s = 0.1\n")
    stats = workdir / f"{name}-stats.json"
    stats.unlink(missing_ok=True)
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    with sim_link(speed=LIVE_SPEED, vehicle=vehicle, stats_json=stats,
                  extra_args=("--state", str(workdir / "ops.json"))) as (sim, link):
        metrics = {m.name: m.value for m in run_script(link, name, speed=LIVE_SPEED, print_fn=lambda s: None)}
    wall = time.perf_counter() - t0
    achieved = json.loads(stats.read_text()).get("achieved_speed", float("nan")) if stats.exists() else float("nan")
    return {"name": name, "error": metrics[LIVE[name][0]], "ops_min": metrics["relay switches"],
            "changes_min": metrics["thruster level changes"], "achieved": achieved, "wall_s": wall,
            "load": 0.5 * (load0 + os.getloadavg()[0])}


def live(runs: int) -> list[dict]:
    import tempfile

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in LIVE:
            for i in range(runs):
                r = live_flight(name, tmp)
                rows.append(r)
                unit = LIVE[name][1]
                print(f"live {name} #{i + 1}: {LIVE[name][0]} {r['error']:.4f} {unit}, {r['ops_min']:.0f} relay "
                      f"operations/min ({r['changes_min']:.0f} level changes), firmware at {r['achieved']:.2f}x "
                      f"of {LIVE_SPEED:g}x, {r['wall_s']:.1f} s wall, load {r['load']:.1f}", flush=True)
    print("| script (live link, --speed 5) | error (mean / worst) | relay operations per minute (mean / worst) | bars |")
    print("|---|---|---|---|")
    for name, (_metric, unit, bar_e, bar_ops) in LIVE.items():
        v = [r for r in rows if r["name"] == name]
        err = [r["error"] for r in v]
        ops = [r["ops_min"] for r in v]
        ok = max(err) <= bar_e and max(ops) <= bar_ops
        print(
            f"| {name} ({len(v)} flights) | {np.mean(err):.3f} / {max(err):.3f} {unit} | {np.mean(ops):.0f} / "
            f"{max(ops):.0f} | {bar_e:g} {unit}, {bar_ops:.0f}/min: {'pass' if ok else 'MISS'} |"
        )
    return rows


def summarise(rows: list[dict]) -> dict:
    """(name, label, life) -> mean error, mean ops/min, worst error, worst ops/min over the seeds."""
    out: dict = {}
    for r in rows:
        out.setdefault((r["name"], r["label"], r["life_h"]), []).append(r)
    return {
        k: {
            "error": float(np.mean([r["error"] for r in v])),
            "ops_min": float(np.mean([r["ops_min"] for r in v])),
            "error_max": float(np.max([r["error"] for r in v])),
            "ops_max": float(np.max([r["ops_min"] for r in v])),
            "changes_min": float(np.mean([r["changes_min"] for r in v])),
            "n": len(v),
        }
        for k, v in out.items()
    }


def plot(summary: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6))
    for ax, name, unit in ((axes[0], "survey", "m"), (axes[1], "heading_hold", "deg")):
        pts = sorted((k[2], v) for k, v in summary.items() if k[0] == name and k[1] in ("sweep", DEFAULT))
        x = [v["ops_min"] for _, v in pts]
        y = [v["error"] for _, v in pts]
        ax.plot(x, y, "o-", color="tab:blue", label="budget sweep (mean of seeds)")
        for i, (life, v) in enumerate(pts):  # labels alternate above and below: close points stay legible
            ax.annotate(
                f"{life:g} h",
                (v["ops_min"], v["error"]),
                textcoords="offset points",
                xytext=(4, 6 if i % 2 == 0 else -12),
                fontsize=8,
            )
        d = next(v for k, v in summary.items() if k[0] == name and k[1] == DEFAULT)
        ax.plot([d["ops_min"]], [d["error"]], "*", ms=16, color="tab:red", label="default budget")
        ax.errorbar(
            [d["ops_min"]],
            [d["error"]],
            yerr=[[0], [d["error_max"] - d["error"]]],
            xerr=[[0], [d["ops_max"] - d["ops_min"]]],
            color="tab:red",
            capsize=3,
            lw=1,
        )
        b = next((v for k, v in summary.items() if k[0] == name and k[1] == BEFORE), None)
        if b is not None:
            ax.plot([b["ops_min"]], [b["error"]], "s", color="0.3", label="before the budget")
            ax.annotate(
                f"before ({b['ops_min']:.0f}/min)",
                (b["ops_min"], b["error"]),
                textcoords="offset points",
                xytext=(-10, 8),
                fontsize=8,
                ha="right",
            )
        bar_e, bar_ops = BARS[name]
        ax.axhline(bar_e, ls="--", color="tab:green", lw=1)
        ax.axvline(bar_ops, ls="--", color="tab:green", lw=1, label=f"bars: {bar_e:g} {unit}, {bar_ops:.0f}/min")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("relay operations per minute, all six relays (log)")
        ax.set_ylabel(f"{ERROR_METRIC[name]} [{unit}]")
        ax.set_title(
            {
                "survey": "Lawnmower survey (AUTO) in a 0.1 m/s cross current",
                "heading_hold": "Heading hold (STABILIZE) at half demand",
            }[name],
            fontsize=10,
        )
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    fig.suptitle("Tracking against relay wear over the switching budget (target life of the relays)", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--plot", default=None)
    ap.add_argument("--seeds", default="5,1,2")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--rows", default=None, metavar="JSON", help="save the flights' figures here (or read them, with --replot)"
    )
    ap.add_argument("--replot", action="store_true", help="plot from --rows without flying")
    ap.add_argument(
        "--live",
        type=int,
        default=0,
        metavar="N",
        help="also fly each closed-loop script N times over the live link (one flight at a time)",
    )
    ap.add_argument("--no-sweep", action="store_true", help="with --live: only the live flights")
    args = ap.parse_args()
    if args.live:
        from _results import machine

        print(
            f"# live link: {machine()}, load average {os.getloadavg()[0]:.2f} at the start, "
            f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}"
        )
        live(args.live)
        if args.no_sweep:
            return
    seeds = [int(s) for s in args.seeds.split(",")]
    import json

    t0 = time.perf_counter()
    if args.replot:
        rows = json.loads(open(args.rows).read())
    else:
        rows = sweep(seeds, args.workers)
        if args.rows:
            with open(args.rows, "w") as f:
                json.dump(rows, f, indent=1)
    wall = time.perf_counter() - t0
    summary = summarise(rows)
    print(
        f"# relay wear trade-off: seeds {seeds}, {len(rows)} flights in {wall:.0f} s on {args.workers} workers "
        f"({platform.processor() or platform.machine()}, {platform.python_version()})"
    )
    print(
        "| manoeuvre | budget (target life) | error (mean / worst) | relay operations per minute (mean / worst) "
        "| thruster level changes per minute |"
    )
    print("|---|---|---|---|---|")
    for (name, label, life), v in sorted(summary.items(), key=lambda kv: (kv[0][0], kv[0][1] != BEFORE, kv[0][2])):
        unit = "m" if name == "survey" else "deg"
        tag = "before the budget" if label == BEFORE else f"{life:g} h" + (" (default)" if label == DEFAULT else "")
        print(
            f"| {name} | {tag} | {v['error']:.3f} / {v['error_max']:.3f} {unit} | {v['ops_min']:.0f} / "
            f"{v['ops_max']:.0f} | {v['changes_min']:.0f} |"
        )
    for r in rows:
        if r["seed"] == seeds[0] and r["label"] == DEFAULT:
            bar_e, bar_ops = BARS[r["name"]]
            ok = r["error"] <= bar_e and r["ops_min"] <= bar_ops
            print(
                f"bar, seed {r['seed']}, {r['name']}: {r['error']:.3f} <= {bar_e:g} and {r['ops_min']:.0f} <= "
                f"{bar_ops:.0f}/min: {'pass' if ok else 'MISS'}"
            )
    if args.plot:
        plot(summary, args.plot)
        print(f"plot -> {args.plot}")


if __name__ == "__main__":
    main()
