"""`hil campaign sweep`: a manoeuvre or programme over a grid or random draws, in batches.

The spec's samples (one row of varied values each) are cut into tasks of
`vehicles_per_task` consecutive samples; each task builds its vehicles and controller
settings and flies them all at once on the onboard law (rov_hil.campaign.batch_flight: the
survey `hil sim` flies, N at a time, sample j with noise seed `seed` of its row), so a task
is thousands of vehicles. Each finished task's rows go to DIR/parts/ID.parquet at once;
DIR/results.parquet is every part, in sample order.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rov_hil.campaign.engine import Engine, Outcome, Task
from rov_hil.campaign.spec import SweepSpec
from rov_hil.campaign.store import STATE_DIR, CampaignStore
from rov_hil.campaign.summary import SWEEP_SUMMARY_FILES
from rov_hil.files import StagedFile

PARTS_DIR = "parts"
# What a sweep writes in its folder (`hil campaign sweep --out DIR` replaces none without --force
# or --resume).
SWEEP_FILES = ("results.parquet", f"{PARTS_DIR}/", f"{STATE_DIR}/", *SWEEP_SUMMARY_FILES)


def build_sample(base, names: list[str], values):
    """The vehicle, controller settings and programme of one sample (names = spec.vary)."""
    from rov_hil.control.autopilot import AutopilotParams
    from rov_hil.model.vehicle import DOF_NAMES

    effects: dict[str, dict[str, float]] = {}
    vfields: dict[str, object] = {}
    ctrl: dict[str, float] = {}
    for name, value in zip(names, values):
        parts = name.split(".")
        value = float(value)
        if parts[0] == "current":
            effects.setdefault("current", {})[parts[1]] = value
        elif parts[0] == "effects":
            effects.setdefault(parts[1], {})[parts[2]] = value
        elif parts[0] == "vehicle":
            if len(parts) == 2:
                vfields[parts[1]] = value
            else:
                tup = list(vfields.get(parts[1], getattr(base, parts[1])))
                tup[DOF_NAMES.index(parts[2])] = value
                vfields[parts[1]] = tuple(tup)
        else:
            ctrl[parts[1]] = value
    v = dataclasses.replace(base, **vfields) if vfields else base
    for effect, params in effects.items():
        v = dataclasses.replace(v, effects=v.effects.with_effect(effect, params))
    # the autopilot `hil sim` flies the vehicle with (sized from its switching budget), as varied
    return v, dataclasses.replace(AutopilotParams.for_budget(v.relay_budget), **ctrl)


def sweep_task(spec: SweepSpec, start: int, values: np.ndarray) -> dict:
    """Fly samples start .. start + len(values) of the spec at once (a Dask task): columns."""
    from rov_hil.control.mission import lawnmower
    from rov_hil.model import load_vehicle
    from rov_hil.model.programmes import programme

    base = load_vehicle(spec.vehicle)
    names = [q.name for q in spec.vary]
    m = len(values)
    seeds = spec.seed * 1_000_003 + start + np.arange(m)
    vehicles, params = [], []
    cache: dict[tuple, tuple] = {}
    for row in values:
        key = tuple(row)
        if key not in cache:  # a grid repeats its rows: one vehicle object each (the batch sets up once)
            cache[key] = build_sample(base, names, row)
        v, p = cache[key]
        vehicles.append(v)
        params.append(p)
    cols: dict[str, np.ndarray] = {"index": start + np.arange(m), "seed": seeds}
    for j, name in enumerate(names):
        cols[name] = values[:, j].astype(float)
    t0 = time.perf_counter()
    if spec.is_survey:
        from rov_hil.campaign.batch_flight import fly_survey_batch

        ms = spec.mission
        mission = lawnmower(lanes=int(ms["lanes"]), lane_length_m=ms["lane_length_m"],
                            lane_spacing_m=ms["lane_spacing_m"], depth_m=ms["depth_m"], speed_m_s=ms["speed_m_s"],
                            heading_deg=ms["heading_deg"])
        if ms["acceptance_radius_m"] != 0.5:
            mission = dataclasses.replace(mission, waypoints=tuple(
                dataclasses.replace(w, acceptance_radius_m=ms["acceptance_radius_m"]) for w in mission.waypoints))
        kernel = spec.task_kernel(m)
        r = fly_survey_batch(vehicles, params, mission, spec.duration_s, spec.dt_s, seeds=seeds,
                             kernel="compiled" if kernel == "compiled" else "auto")
        for metric in spec.metrics:
            cols[metric] = getattr(r, metric)
        cols["finished"] = r.finished
        ok = r.finished.copy()
        if "max_time_s" in spec.success:
            ok &= r.survey_time_s <= spec.success["max_time_s"]
        if "max_cross_track_m" in spec.success:
            ok &= np.nan_to_num(r.max_cross_track_m, nan=np.inf) <= spec.success["max_cross_track_m"]
        if "max_depth_rmse_m" in spec.success:
            ok &= np.nan_to_num(r.depth_rmse_m, nan=np.inf) <= spec.success["max_depth_rmse_m"]
        cols["success"] = ok
    else:
        from rov_hil.campaign.batch_flight import fly_programme_batch

        seeded = spec.programme in ("prbs", "mixed")
        progs = [programme(spec.programme, seed=int(s)) for s in seeds] if seeded else [programme(spec.programme)] * m
        kernel = spec.task_kernel(m)
        r = fly_programme_batch(vehicles, progs, spec.duration_s, spec.dt_s)
        for metric in (*spec.metrics, "final_north_m", "final_east_m"):
            cols[metric] = getattr(r, metric)
    cols["simulated_s"] = r.simulated_s
    seconds = time.perf_counter() - t0
    return {"columns": {k: np.asarray(v) for k, v in cols.items()}, "vehicle_steps": int(r.vehicle_steps),
            "sim_s": seconds, "kernel": kernel}


def task_list(spec: SweepSpec, table: np.ndarray) -> list[Task]:
    per = spec.vehicles_per_task
    return [Task(f"t{i // per:06d}", (spec, i, table[i:i + per]), label=f"samples {i}-{min(i + per, len(table)) - 1}")
            for i in range(0, len(table), per)]


@dataclass(frozen=True)
class SweepPlan:
    """What a sweep into `out` would run (plan_sweep): every task, and those still to do."""

    spec: SweepSpec
    out: Path
    store: CampaignStore
    samples: int
    tasks: tuple[Task, ...]
    todo: tuple[Task, ...]
    resume: bool

    def describe(self) -> str:
        """What `hil campaign sweep --check` prints: the spec, and what a resume would skip."""
        text = self.spec.describe()
        if self.resume:
            text += f"\nresuming in {self.out}: {len(self.tasks) - len(self.todo)} of {len(self.tasks)} tasks done"
        elif self.store.replacing:
            text += f"\nstarting anew in {self.out}: the campaign there is replaced"
        return text


def plan_sweep(spec: SweepSpec, out: Path, *, resume: bool = False, force: bool = False) -> SweepPlan:
    """Everything the sweep checks before it runs (the campaign in `out`, what is done there),
    creating nothing: `--check` and the real run both start here."""
    table = spec.samples_table()
    store = CampaignStore(out, "sweep", spec.as_dict() | {"source": None}, resume=resume, force=force)
    tasks = task_list(spec, table)
    done = store.succeeded()
    parts = out / PARTS_DIR
    todo = [t for t in tasks if t.id not in done or not (parts / f"{t.id}.parquet").exists()]
    return SweepPlan(spec, out, store, len(table), tuple(tasks), tuple(todo), resume)


def run_sweep_campaign(spec: SweepSpec, out: Path, *, scheduler: str | None = None, workers: int | None = None,
                       resume: bool = False, force: bool = False, stream=None) -> dict:
    """Run (or resume) a sweep into out; returns the figures the command prints."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from rov_hil.campaign.summary import write_sweep_summary

    stream = stream or sys.stderr
    plan = plan_sweep(spec, out, resume=resume, force=force)
    store, tasks, todo = plan.store, plan.tasks, plan.todo
    parts = out / PARTS_DIR
    if resume:
        print(f"hil campaign: resuming: {len(tasks) - len(todo)} of {len(tasks)} tasks already done", file=stream)

    def record(o: Outcome) -> None:
        rec = {"ok": o.ok, "id": o.task.id, "label": o.task.label, "seconds": o.seconds, "cpu_s": o.cpu_s,
               "worker": o.worker, "started_unix_s": o.started_unix_s, "finished_unix_s": time.time()}
        if o.ok:
            cols = o.value["columns"]
            with StagedFile(parts / f"{o.task.id}.parquet") as tmp:
                pq.write_table(pa.table(cols), tmp)
            rec.update(rows=int(len(cols["index"])), vehicle_steps=o.value["vehicle_steps"], sim_s=o.value["sim_s"],
                       kernel=o.value.get("kernel"),
                       simulated_s=float(np.sum(cols["simulated_s"])))
        else:
            rec["error"] = o.error
            print(f"hil campaign: task {o.task.id} ({o.task.label}): failed: {o.error}", file=stream)
        store.write(o.task.id, rec)

    t0 = time.perf_counter()
    if todo:
        # The cluster first: one that does not answer leaves no folder behind.
        with Engine(scheduler, workers, stream=stream) as eng:
            store.open(PARTS_DIR)
            ok = False
            try:
                eng.run(sweep_task, todo, record, label=f"sweeping {plan.samples} simulations",
                        key_prefix=f"sweep-{store.fingerprint}")
                ok = True
            finally:
                store.close(ok=ok)
    wall = time.perf_counter() - t0
    records = store.records()
    files = [parts / f"{t.id}.parquet" for t in tasks if records.get(t.id, {}).get("ok")]
    tables = [pq.read_table(f) for f in files if f.exists()]
    results = pa.concat_tables(tables).sort_by("index") if tables else pa.table({"index": pa.array([], pa.int64())})
    with StagedFile(out / "results.parquet") as tmp:
        pq.write_table(results, tmp)
    if "simulated_s" not in results.column_names:
        results = results.append_column("simulated_s", pa.array(np.zeros(results.num_rows)))
    fig = write_sweep_summary(out, spec, results, [records[t.id] for t in tasks if t.id in records])
    run_now = [records[t.id] for t in todo if t.id in records and records[t.id].get("ok")]
    run_minutes = sum(r.get("simulated_s", 0.0) for r in run_now) / 60.0
    return {"rows": results.num_rows, "tasks": len(tasks), "failed": fig["failed"], "wall_s": wall,
            "vehicle_minutes": run_minutes, "vehicle_minutes_total": fig["vehicle_minutes"],
            "vehicle_steps": sum(r.get("vehicle_steps", 0) for r in run_now)}


__all__ = ["SWEEP_FILES", "SweepPlan", "build_sample", "plan_sweep", "run_sweep_campaign", "sweep_task", "task_list"]
