"""`hil tune` end to end, without argparse: read, search, write the file and the report, upload.

Keywords in, files out: the CLI (rov_hil.cli.tune) builds its frozen config and passes its
fields here. Every output is written to a temporary name beside it and moved into place,
so a stopped tune never leaves half a parameter file.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from pathlib import Path

from rov_hil.errors import UserError
from rov_hil.files import StagedFile
from rov_hil.model import Vehicle, load_vehicle
from rov_hil.tune.draws import read_diagnosis
from rov_hil.tune.journal import Journal
from rov_hil.tune.paramfile import read_params, write_params, write_qgc
from rov_hil.tune.report import report_paths, write_report
from rov_hil.tune.search import TuneResult, TuneSettings, tune
from rov_hil.tune.space import TASK_DIMENSIONS, check_values, defaults, table, tasks_of


def journal_path(params_path: str | Path) -> Path:
    return Path(f"{Path(params_path).with_suffix('')}.tune-journal.jsonl")


def outputs(out: str | Path, *, qgc: str | Path | None = None) -> list[Path]:
    """Every file a tune writes besides --out (for the CLI to check before it starts)."""
    return [*report_paths(out).values(), journal_path(out), *([Path(qgc)] if qgc else [])]


def start_values(vehicle: Vehicle, start_file: str | Path | None) -> tuple[dict[str, float], list[str]]:
    """The values the search starts from (the vehicle's defaults, a --start file on top) and
    the names the file gave."""
    values = defaults(vehicle)
    if start_file is None:
        return values, []
    given = read_params(start_file)
    check_values(given, vehicle, source=str(start_file))
    values.update(given)
    return values, list(given)


def run_tune(*, vehicle_file: str | Path, task: str, out: str | Path, diagnosis: str | Path | None = None,
             start: str | Path | None = None, current_max_m_s: float = 0.15, draws: int = 8, check_draws: int = 5,
             generations: int = 20, population: int | None = None, seed: int = 0, tolerance: float = 0.05,
             budget_share: float = 1.0, ops_max_per_min: float | None = None,
             scheduler: str | None = None, workers: int | None = None, resume: bool = False,
             qgc: str | Path | None = None, print_fn=print, stream=None) -> tuple[TuneResult, dict[str, float]]:
    """Tune, write the parameter file (and its QGC copy), the report; return the result and
    the file's values."""
    from rov_hil.campaign.engine import Engine

    vehicle = load_vehicle(vehicle_file)
    uncertain = read_diagnosis(diagnosis) if diagnosis is not None else []
    values, given = start_values(vehicle, start)
    settings = TuneSettings(tasks=tasks_of(task), draws=draws, check_draws=check_draws,
                            current_max_m_s=current_max_m_s, generations=generations, population=population,
                            seed=seed, tolerance=tolerance, budget_share=budget_share,
                            ops_max_per_min=ops_max_per_min)
    jsettings = settings.journal_settings(vehicle, values, uncertain)
    jpath = journal_path(out)
    journal = Journal.resume(jpath, jsettings) if resume else Journal.create(jpath, jsettings)
    if resume:
        print_fn(f"hil tune: resuming from {jpath} ({len(journal.flights)} flights kept)")
    for u in uncertain:
        print_fn(f"hil tune: drawing {u.effect}.{u.parameter} in its 95 % interval [{u.lo:.4g}, {u.hi:.4g}]")
    try:
        with Engine(scheduler, workers, command="hil tune", stream=stream or sys.stderr) as engine:
            result = tune(vehicle, settings, start=values, engine=engine, journal=journal, uncertain=uncertain,
                          stream=stream)
    except KeyboardInterrupt:
        print_fn(f"hil tune: stopped; {len(journal.flights)} flights kept in {jpath}: the same command with "
                 "--resume goes on from there")
        raise
    searched = [d.name for t in settings.tasks for d in TASK_DIMENSIONS[t]]
    file_values = {n: result.final[n] for n in dict.fromkeys([*searched, *given])}
    header = [f"hil tune {task} for {vehicle.name} ({vehicle_file})", "MAVProxy: param load FILE"]
    out = Path(out)
    with StagedFile(out) as tmp:  # whole or not at all (rov_hil.files)
        write_params(tmp, file_values, header)
    if qgc is not None:
        with StagedFile(qgc) as tmp:
            write_qgc(tmp, file_values, header=header)
    write_report(result, file_values, out, vehicle_name=vehicle.name, vehicle_file=str(vehicle_file),
                 diagnosis=str(diagnosis) if diagnosis is not None else None)
    return result, file_values


def upload_file(values: Mapping[str, float], vehicle: Vehicle, *, port: str, baud: int = 115200,
                connect_timeout_s: float = 5.0):
    """Open the vehicle's serial port and upload (rov_hil.tune.upload); the lines."""
    from rov_hil.link.vehicle_link import VehicleLink
    from rov_hil.tune.upload import upload

    link = VehicleLink.open(port, baud, reconnect=False)
    try:
        link.wait_heartbeat(connect_timeout_s)
        return upload(link, values, table(vehicle))
    finally:
        link.close()


def link_params(path: str | Path, vehicle: Vehicle) -> dict[str, float]:
    """`hil run --params`: the file, checked against the vehicle's table (names and bounds)."""
    values = read_params(path)
    check_values(values, vehicle, source=str(path), over_link=True)
    return values


def upload_before_flight(link, values: Mapping[str, float], vehicle: Vehicle, *, say=print) -> None:
    """`hil run --params` onto the connected vehicle. A name it lacks is said and skipped; a
    value it refuses stops the run with a UserError (it would fly another tune than asked)."""
    from rov_hil.tune.upload import summary, upload

    lines = upload(link, values, table(vehicle))
    for line in lines:
        if not line.ok:
            say(f"--params {line.line()}")
    say(f"--params: {summary(lines)}")
    refused = [x for x in lines if not (x.ok or x.absent)]
    if refused:
        raise UserError(f"--params: the vehicle refused {', '.join(x.name for x in refused)} ({refused[0].reason})")
