"""`hil campaign diagnose`: `hil diagnose` on every flight of a set, one Dask task each.

Each flight is diagnosed by the public workflow (rov_hil.diagnose.workflow.diagnose) into its
own folder, exactly as `hil diagnose FLIGHT --out DIR/NAME` does, and its row of the summary
is read from the report it wrote (report.json), so whatever the diagnosis learns to say
reaches the campaign without a change here.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import struct
import time
from dataclasses import dataclass
from pathlib import Path

from rov_hil.campaign.engine import Engine, Outcome, Task
from rov_hil.campaign.store import STATE_DIR, CampaignStore
from rov_hil.campaign.summary import DIAGNOSE_SUMMARY_FILES
from rov_hil.errors import UserError


@dataclass(frozen=True)
class DiagnoseJob:
    flight: Path
    name: str  # its folder under DIR


def flight_date(path: str | Path) -> str | None:
    """UTC time of a .tlog's first record (its 8-byte big-endian microsecond stamp), ISO 8601."""
    try:
        with open(path, "rb") as f:
            head = f.read(8)
    except OSError:
        return None
    if len(head) < 8:
        return None
    usec = struct.unpack(">Q", head)[0]
    # 2000-01-01 .. 2100-01-01: anything else is not a tlog's wall clock
    if not 946_684_800e6 <= usec <= 4_102_444_800e6:
        return None
    return dt.datetime.fromtimestamp(usec / 1e6, dt.UTC).isoformat(timespec="seconds")


def jobs_for(flights: list[Path]) -> list[DiagnoseJob]:
    """One job per flight; folders named after the log, made unique when two logs share a name."""
    seen: dict[str, int] = {}
    out = []
    resolved = set()
    for f in flights:
        key = str(f.resolve())
        if key in resolved:
            raise UserError(f"{f}: given twice")
        resolved.add(key)
        if not f.exists():
            raise UserError(f"{f}: no such flight log")
        if f.is_dir():
            raise UserError(f"{f}: a folder, not a flight log (give the .tlog files, e.g. {f}/*.tlog)")
        stem = f.stem
        n = seen.get(stem, 0)
        seen[stem] = n + 1
        name = stem if n == 0 else f"{stem}-{hashlib.sha1(key.encode()).hexdigest()[:6]}"
        out.append(DiagnoseJob(f, name))
    return out


def diagnose_flight(flight: str, vehicle_path: str | None, out_dir: str, rrd: bool,
                    segment_s: float | None) -> dict:
    """Diagnose one flight into out_dir (a Dask task); the summary row of its report."""
    from rov_hil.diagnose.report import write_report
    from rov_hil.diagnose.workflow import diagnose
    from rov_hil.model import load_vehicle

    t0 = time.perf_counter()
    vehicle = load_vehicle(vehicle_path)
    # one process per flight: the cluster is the parallelism, not the fit pool
    segment = {} if segment_s is None else {"segment_s": segment_s}
    d = diagnose(flight, vehicle, workers=1, progress=False, **segment)
    js = write_report(d, out_dir, rrd=rrd)
    duration = d.data.flight.duration_s if d.data.flight is not None else d.data.t_end_s - d.data.t_start_s
    return row_from_report(js, flight=flight, vehicle=vehicle.name, out_dir=out_dir, duration_s=duration,
                           diagnose_s=time.perf_counter() - t0)


def _ci(p: dict) -> tuple[float | None, float | None]:
    ci = p.get("ci95")
    return (ci[0], ci[1]) if ci else (None, None)


def row_from_report(js: dict, *, flight: str, vehicle: str, out_dir: str, duration_s: float | None,
                    diagnose_s: float) -> dict:
    """One summary row from a diagnosis's report.json (its public result record)."""
    params: dict[str, dict] = {}
    found = [(js.get("written_effect"), js.get("parameters") or {})]
    found += [(f["effect"], f.get("parameters") or {}) for f in js.get("further_effects", [])]
    for effect, table in found:
        if not effect:
            continue
        for name, p in table.items():
            if not p.get("revealed") or p.get("held_at_vehicle_value"):
                continue
            lo, hi = _ci(p)
            params[f"{effect}.{name}"] = {"value": p.get("value"), "lo": lo, "hi": hi}
    gb, ga = js.get("gap_before", {}).get("total"), js.get("gap_after", {}).get("total")
    return {
        "flight": str(flight), "name": Path(out_dir).name, "vehicle": vehicle, "date": flight_date(flight),
        "duration_s": duration_s, "verdict": js.get("effect"), "effects": list(js.get("effects", [])),
        "ambiguous_between": list(js.get("ambiguous_between") or []), "reason": js.get("reason"),
        "parameters": params, "gap_before": gb, "gap_after": ga, "gap_reduction": js.get("gap_reduction"),
        "further_search": js.get("further_search", ""), "notes": list(js.get("notes", [])),
        "diagnose_s": diagnose_s, "stage_s": js.get("timing_s", {}), "report": str(Path(out_dir) / "report.md"),
    }


def campaign_files(flights: list[Path]) -> tuple[str, ...]:
    """What a diagnose campaign over these flights writes in its folder (glob patterns): each
    flight's report folder, the summary and the campaign's records."""
    return (*(f"{j.name}/" for j in jobs_for(flights)), *DIAGNOSE_SUMMARY_FILES, f"{STATE_DIR}/")


def run_diagnose_campaign(flights: list[Path], out: Path, *, vehicle: Path | None = None,
                          scheduler: str | None = None, workers: int | None = None, resume: bool = False,
                          force: bool = False, rrd: bool = True, segment_s: float | None = None, stream=None) -> dict:
    """Diagnose every flight (skipping those already done with --resume); write the summary."""
    import sys

    from rov_hil.campaign.summary import write_diagnose_summary

    stream = stream or sys.stderr
    if not flights:
        raise UserError("no flight logs given")
    if vehicle is not None:
        from rov_hil.model import load_vehicle

        load_vehicle(vehicle)  # one-line error now, not one per task
    if segment_s is not None and segment_s <= 0.5:
        raise UserError("--segment must be longer than 0.5 s")
    jobs = jobs_for(flights)
    inputs = {"flights": sorted(str(j.flight.resolve()) for j in jobs),
              "vehicle": str(vehicle.resolve()) if vehicle else None, "segment_s": segment_s}
    store = CampaignStore(out, "diagnose", inputs, resume=resume, force=force)
    done = store.succeeded()
    tasks = [Task(j.name, (str(j.flight.resolve()), str(vehicle.resolve()) if vehicle else None,
                           str((out / j.name).resolve()), rrd, segment_s), label=str(j.flight))
             for j in jobs if j.name not in done]
    if resume:
        print(f"hil campaign: resuming: {len(jobs) - len(tasks)} of {len(jobs)} flights already done", file=stream)

    t0 = time.perf_counter()

    def record(o: Outcome) -> None:
        rec = {"ok": o.ok, "id": o.task.id, "flight": o.task.label, "seconds": o.seconds, "cpu_s": o.cpu_s,
               "worker": o.worker, "started_unix_s": o.started_unix_s, "finished_unix_s": time.time()}
        if o.ok:
            rec["row"] = o.value
        else:
            rec["error"] = o.error
            print(f"hil campaign: {o.task.label}: failed: {o.error}", file=stream)
        store.write(o.task.id, rec)

    outcomes: list[Outcome] = []
    n_workers = 0
    if tasks:
        # The cluster first: one that does not answer leaves no folder behind.
        with Engine(scheduler, workers, stream=stream) as eng:
            store.open()
            ok = False
            try:
                n_workers = eng.n_workers
                outcomes = eng.run(diagnose_flight, tasks, record, label=f"diagnosing {len(tasks)} flights",
                                   key_prefix=f"diagnose-{store.fingerprint}")
                ok = True
            finally:
                store.close(ok=ok)
    wall = time.perf_counter() - t0
    records = store.records()
    summary = write_diagnose_summary(out, [records[j.name] for j in jobs if j.name in records])
    failed = [r for r in records.values() if not r.get("ok")]
    return {"flights": len(jobs), "run": len(outcomes), "failed": len(failed), "wall_s": wall,
            "workers": n_workers, **summary}


__all__ = ["DiagnoseJob", "campaign_files", "diagnose_flight", "flight_date", "jobs_for", "row_from_report",
           "run_diagnose_campaign"]
