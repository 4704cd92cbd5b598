"""`hil tune`: search the onboard autopilot's parameters on the vehicle's model, write them
as a parameter file MAVProxy loads, report, and (with --upload) set them on the vehicle.

    hil tune VEHICLE.toml --task survey|heading_hold|depth_hold|all --out tuned.params
        [--diagnosis DIR] [--current-max 0.15] [--draws 8] [--generations 20] [--start FILE]
        [--scheduler ADDRESS | --workers N] [--resume] [--upload --port DEVICE]

The library does the work (rov_hil.tune.workflow); this module declares the command (its
config, where each option applies) and prints.
"""

from __future__ import annotations

import signal
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

from rov_hil.cli.command import Rule, declare
from rov_hil.cli.options import BAUD_RATES, SEED_MAX, WORKERS_MAX, InputFile, InputFolder, Name, Number, OutputFile
from rov_hil.cli.paths import check_output, os_errors


@dataclass(frozen=True)
class TuneConfig:
    """Everything `hil tune` was asked; the search's part goes to run_tune as keywords."""

    vehicle_file: Path
    task: str
    out: Path
    diagnosis: Path | None = None
    start: Path | None = None
    current_max_m_s: float = 0.15
    draws: int = 8
    check_draws: int = 5
    generations: int = 20
    population: int | None = None
    tolerance: float = 0.05
    budget_share: float = 1.0
    ops_max_per_min: float | None = None
    seed: int = 0
    scheduler: str | None = None
    workers: int | None = None
    resume: bool = False
    qgc: Path | None = None
    force: bool = False
    upload: bool = False
    port: str | None = None
    baud: int = 115200
    connect_timeout_s: float = 5.0

    def search_keywords(self) -> dict:
        kw = asdict(self)
        for k in ("force", "upload", "port", "baud", "connect_timeout_s"):
            kw.pop(k)
        return kw


_UPLOAD_ONLY = "applies to --upload only (nothing is sent without it)"
RULES = (
    Rule("port", "--port says where to --upload; without --upload nothing is sent", only_with=("upload",)),
    Rule("upload", "--upload needs the vehicle's serial device: --port DEVICE", only_with=("port",)),
    Rule("baud", f"--baud {_UPLOAD_ONLY}", only_with=("upload",)),
    Rule("connect_timeout_s", f"--connect-timeout {_UPLOAD_ONLY}", only_with=("upload",)),
    Rule("workers", "--workers sizes the local cluster; an existing cluster (--scheduler) has its own",
         not_with=("scheduler",)),
)


def register(sub) -> None:
    from rov_hil.tune.space import TASK_CHOICES

    p = sub.add_parser(
        "tune", help="search the onboard autopilot's parameters on the vehicle's model; write a parameter file",
        description="Tune the onboard autopilot (heading PD, depth PID, LOS look-ahead, steering and relay cycles, "
                    "timed-steering gaps) for the tasks, on the vehicle file's model, under its relay budget, robust "
                    "over currents, sensor noise and a diagnosis's uncertainty. Writes a parameter file MAVProxy's "
                    "`param load` reads and a report beside it (docs/TUNE.md).")
    p.add_argument("vehicle_file", type=InputFile("vehicle"), metavar="VEHICLE.toml",
                   help="the vehicle file (e.g. the vehicle.toml `hil diagnose` wrote)")
    p.add_argument("--task", required=True, type=Name("task", TASK_CHOICES), metavar="TASK",
                   help="survey, heading_hold, depth_hold or all")
    p.add_argument("--out", required=True, type=OutputFile("parameter file", (".params", ".parm"), option="--out"),
                   metavar="FILE.params", help="the tuned parameters (the report goes beside it)")
    p.add_argument("--diagnosis", type=InputFolder("diagnosis folder", "report.json"), default=None, metavar="DIR",
                   help="a `hil diagnose` folder: its effects' parameters are drawn within their 95%% intervals")
    p.add_argument("--start", type=InputFile("parameter file"), default=None, metavar="FILE",
                   help="start from these parameters (default: the vehicle's defaults)")
    p.add_argument("--current-max", dest="current_max_m_s", type=Number(float, at_least=0, at_most=2.0, unit="m/s"),
                   default=0.15,
                   metavar="M_S", help="currents up to this speed, any direction (default 0.15 m/s)")
    p.add_argument("--draws", type=Number(int, at_least=1, at_most=200), default=8, metavar="N",
                   help="conditions (current, noise seed, diagnosis draw) every candidate flies (default 8)")
    p.add_argument("--check-draws", type=Number(int, at_least=1, at_most=200), default=5, metavar="N",
                   help="fresh conditions for the before/after check (default 5)")
    p.add_argument("--generations", type=Number(int, at_least=1, at_most=1000), default=20, metavar="N",
                   help="CMA-ES generations per task (default 20)")
    p.add_argument("--population", type=Number(int, at_least=2, at_most=1000), default=None, metavar="N",
                   help="candidates per generation (default CMA-ES's: 8 or 9 for these tasks)")
    p.add_argument("--tolerance", type=Number(float, at_least=0, at_most=1.0), default=0.05, metavar="SHARE",
                   help="the chosen point: the fewest relay operations within this share of the best tracking "
                        "(default 0.05)")
    p.add_argument("--budget-share", type=Number(float, above=0, at_most=1.0), default=1.0, metavar="SHARE",
                   help="a constraint: in every draw the busiest relay within this share of the rate the vehicle "
                        "file's relay budget allows (default 1: all of it)")
    p.add_argument("--ops-max", dest="ops_max_per_min", type=Number(float, above=0, at_most=100000, unit="/min"),
                   default=None, metavar="PER_MIN",
                   help="a constraint: in every draw all relays together within this many operations a minute, for "
                        "every task tuned (default each task's own: survey 300, heading_hold 180, depth_hold 30)")
    p.add_argument("--seed", type=Number(int, at_least=0, at_most=SEED_MAX), default=0,
                   help="seed of the draws and of CMA-ES")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="an existing Dask scheduler (host:port) to fly on; default a local cluster")
    p.add_argument("--workers", type=Number(int, at_least=1, at_most=WORKERS_MAX), default=None, metavar="N",
                   help="local cluster: worker processes (default one per core)")
    p.add_argument("--resume", action="store_true",
                   help="go on from the journal a stopped tune with the same --out left (FILE.tune-journal.jsonl)")
    p.add_argument("--qgc", type=OutputFile("parameter file", (".params", ".txt"), option="--qgc"), default=None,
                   metavar="FILE", help="also write the parameters in QGroundControl's format")
    p.add_argument("--force", action="store_true", help="replace an existing --out, its report and journal")
    p.add_argument("--upload", action="store_true",
                   help="then set the parameters on the vehicle (PARAM_SET), read each back, say which were refused")
    p.add_argument("--port", default=None, metavar="DEVICE", help="with --upload: the vehicle's serial device")
    p.add_argument("--baud", type=Number(int, at_least=BAUD_RATES[0], at_most=BAUD_RATES[1]), default=115200,
                   help="with --upload: baud rate")
    p.add_argument("--connect-timeout", dest="connect_timeout_s", type=Number(float, above=0, at_most=600, unit="s"),
                   default=5.0, metavar="S",
                   help="with --upload: seconds to wait for the vehicle's heartbeat (default 5)")
    declare(p, TuneConfig, run, RULES)


def run(config: TuneConfig) -> int:
    # A tune stopped by SIGTERM (a job's time limit, a `kill`) stops as at Ctrl-C: the flights
    # so far stay in the journal for --resume, and the cluster is shut down.
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        return _run(config)
    finally:
        signal.signal(signal.SIGTERM, previous)


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def _run(cfg: TuneConfig) -> int:
    from rov_hil.model import load_vehicle
    from rov_hil.tune.flights import TASKS
    from rov_hil.tune.report import report_paths
    from rov_hil.tune.upload import summary
    from rov_hil.tune.workflow import journal_path, outputs, run_tune, upload_file

    inputs = [cfg.vehicle_file, cfg.start]
    for path in outputs(cfg.out):
        if cfg.resume and path == journal_path(cfg.out):
            continue
        check_output(path, option="beside --out", inputs=inputs, force=cfg.force or cfg.resume)
    with os_errors(cfg.out, "writing the tune's files"):
        result, values = run_tune(**cfg.search_keywords())
    for t in result.tasks:
        if not t.chosen.score.feasible:
            cap = result.settings.ops_cap(t.task)
            print(f"hil tune: {t.task}: no candidate kept the busiest relay within {cfg.budget_share:g} of its "
                  f"budget and all relays within {cap:.0f} operations a minute in every draw; kept the one nearest "
                  f"to that that tracks no worse than the start (more --generations, or a larger --budget-share or "
                  f"--ops-max)", file=sys.stderr)
        unit = TASKS[t.task].unit
        print(f"{t.task}: {TASKS[t.task].metric} {t.before.tracking_mean:.3g} -> {t.after.tracking_mean:.3g} {unit} "
              f"(worst {t.before.tracking_worst:.3g} -> {t.after.tracking_worst:.3g}), relay operations "
              f"{t.before.ops_mean:.0f} -> {t.after.ops_mean:.0f} per minute, budget use "
              f"{t.before.budget_use_worst:.2f} -> {t.after.budget_use_worst:.2f} "
              f"({cfg.check_draws} fresh draws)")
        if t.kept_start:
            print(f"hil tune: {t.task}: the fresh draws did not confirm the search's choice ({TASKS[t.task].metric} "
                  f"{t.before.tracking_mean:.3g} -> {t.tuned.tracking_mean:.3g} {unit}, worst "
                  f"{t.before.tracking_worst:.3g} -> {t.tuned.tracking_worst:.3g}): its parameters kept as they were")
    print(f"{len(values)} parameters -> {cfg.out}; report -> {report_paths(cfg.out)['md']} "
          f"({result.flights_flown} flights flown, {result.flights_reused} from the journal, {result.wall_s:.0f} s)")
    if not cfg.upload:
        return 0
    lines = upload_file(values, load_vehicle(cfg.vehicle_file), port=cfg.port, baud=cfg.baud,
                        connect_timeout_s=cfg.connect_timeout_s)
    for line in lines:
        print(f"upload: {line.line()}")
    print(f"upload: {summary(lines)}")
    # A name the vehicle lacks is said and skipped (a board without positioning has no LOS
    # parameters); a value it refused is a failure.
    return 0 if all(x.ok or x.absent for x in lines) else 2
