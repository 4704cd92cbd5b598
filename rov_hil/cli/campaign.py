"""`hil campaign`: many flights diagnosed, or a sweep of simulations, as tasks on Dask."""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

from rov_hil.cli.command import Rule, declare
from rov_hil.cli.diagnose import SEGMENT_MAX_S
from rov_hil.cli.options import WORKERS_MAX, InputFile, Number, OutputFile
from rov_hil.cli.paths import flight_log_problem
from rov_hil.errors import UserError


@dataclass(frozen=True)
class CampaignDiagnoseConfig:
    flights: tuple[Path, ...]
    out: Path
    vehicle: Path | None = None
    segment_s: float | None = None
    no_rrd: bool = False
    scheduler: str | None = None
    workers: int | None = None
    resume: bool = False
    force: bool = False


@dataclass(frozen=True)
class SweepConfig:
    spec: Path
    out: Path
    check: bool = False
    scheduler: str | None = None
    workers: int | None = None
    resume: bool = False
    force: bool = False


ENGINE_RULES = (
    Rule("workers", "--workers sizes the local cluster; an existing cluster (--scheduler) has its own",
         not_with=("scheduler",)),
    Rule("resume", "--resume continues the campaign in --out, --force starts it anew: not both", not_with=("force",)),
)
SWEEP_RULES = (
    Rule("scheduler", "--scheduler does not apply to --check (it says what would run, and runs nothing)",
         not_with=("check",)),
    Rule("workers", "--workers does not apply to --check (it says what would run, and runs nothing)",
         not_with=("check",)),
    *ENGINE_RULES,
)


def _engine_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("engine (Dask)")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="an existing Dask scheduler (e.g. tcp://10.0.0.5:8786) instead of a local cluster")
    g.add_argument("--workers", type=Number(int, at_least=1, at_most=WORKERS_MAX), default=None, metavar="N",
                   help="worker processes of the local cluster (default: one per core)")
    g.add_argument("--resume", action="store_true", help="continue the campaign in --out: skip the tasks already done")
    g.add_argument("--force", action="store_true", help="start anew in an --out that holds a campaign, replacing it")


def _diagnose_files(config: CampaignDiagnoseConfig) -> tuple[str, ...]:
    from rov_hil.campaign.diagnose import campaign_files

    return campaign_files(list(config.flights))


def _sweep_files(config: SweepConfig) -> tuple[str, ...]:
    from rov_hil.campaign.sweep import SWEEP_FILES

    return SWEEP_FILES


def register(sub) -> None:
    p = sub.add_parser("campaign", help="diagnose many flights, or sweep many simulations, on a Dask cluster",
                       description="Run many diagnoses or simulations as tasks on Dask: a local cluster with "
                                   "one worker process per core by default, or an existing cluster "
                                   "(--scheduler). Results are written as each task finishes.")
    csub = p.add_subparsers(dest="campaign_command", metavar="KIND", required=True)
    d = csub.add_parser("diagnose", help="`hil diagnose` on every flight, plus a summary across them",
                        description="Diagnose every flight into DIR/NAME/ (as `hil diagnose` does), and write "
                                    "DIR/summary.parquet and DIR/summary.md (effects across flights, each "
                                    "parameter against flight date with its interval and trend).")
    d.add_argument("flights", type=InputFile("flight log", (".tlog",)), nargs="+", metavar="FLIGHT.tlog")
    d.add_argument("--out", type=OutputFile("campaign folder", is_dir=True, holds=_diagnose_files, option="--out"),
                   required=True, metavar="DIR", help="campaign folder")
    d.add_argument("--vehicle", type=InputFile("vehicle"), default=None, metavar="VEHICLE.toml",
                   help="vehicle file of the nominal model (default AMC ROV-IV)")
    d.add_argument("--segment", dest="segment_s", type=Number(float, above=0.5, at_most=SEGMENT_MAX_S, unit="s"),
                   default=None, metavar="S", help="segment length in seconds (default 3)")
    d.add_argument("--no-rrd", action="store_true", help="skip each flight's Rerun recording")
    _engine_args(d)
    declare(d, CampaignDiagnoseConfig, run_diagnose, ENGINE_RULES)
    s = csub.add_parser("sweep", help="a manoeuvre or programme flown over a grid or random draws (TOML spec)",
                        description="Fly a manoeuvre or relay programme over a grid or random draws of vehicle "
                                    "coefficients, effects, current, controller parameters and seeds, as "
                                    "batches of thousands of vehicles per task (docs/CAMPAIGNS.md).")
    s.add_argument("spec", type=InputFile("campaign spec", (".toml",)), metavar="SPEC.toml")
    s.add_argument("--out", type=OutputFile("campaign folder", is_dir=True, holds=_sweep_files, option="--out"),
                   required=True, metavar="DIR", help="campaign folder")
    s.add_argument("--check", action="store_true",
                   help="run every check the sweep runs (the spec, --out, --resume), say what it would run, and stop")
    _engine_args(s)
    declare(s, SweepConfig, run_sweep, SWEEP_RULES)


def run_diagnose(config: CampaignDiagnoseConfig) -> int:
    from rov_hil.campaign.diagnose import run_diagnose_campaign

    problems = [flight_log_problem(f) for f in config.flights]
    if all(problems):  # one broken flight is recorded and the others go on; none at all is a usage error
        raise UserError(problems[0] + ("" if len(problems) == 1 else f" (nor are the other {len(problems) - 1})"))
    res = run_diagnose_campaign(list(config.flights), config.out, vehicle=config.vehicle, scheduler=config.scheduler,
                                workers=config.workers, resume=config.resume, force=config.force,
                                rrd=not config.no_rrd, segment_s=config.segment_s)
    verdicts = ", ".join(f"{k} x{v}" for k, v in sorted(res["verdicts"].items(), key=lambda kv: -kv[1])) or "none"
    print(
        f"{res['flights']} flights: {res['diagnosed']} diagnosed, {res['failed']} failed "
        f"({res['run']} run now, {res['wall_s']:.1f} s); effects: {verdicts} -> {config.out}/summary.md"
    )
    return 1 if res["failed"] else 0


def run_sweep(config: SweepConfig) -> int:
    from rov_hil.campaign.spec import load_spec
    from rov_hil.campaign.sweep import plan_sweep, run_sweep_campaign

    spec = load_spec(config.spec)
    if config.check:
        print(plan_sweep(spec, config.out, resume=config.resume, force=config.force).describe())
        return 0
    res = run_sweep_campaign(spec, config.out, scheduler=config.scheduler, workers=config.workers,
                             resume=config.resume, force=config.force)
    rate = res["vehicle_minutes"] / res["wall_s"] if res["wall_s"] > 0 else float("nan")
    print(
        f"{spec.name}: {res['rows']} simulations in {res['tasks']} tasks ({res['failed']} failed), "
        f"{res['vehicle_minutes']:,.0f} vehicle-minutes in {res['wall_s']:.1f} s ({rate:,.1f} per second) "
        f"-> {config.out}/summary.md"
    )
    return 1 if res["failed"] else 0


def main(argv: list[str] | None = None) -> int:
    """`python -m rov_hil.cli.campaign KIND ...`: the same command without the rest of the CLI."""
    from rov_hil.cli.main import main as hil

    return hil(["campaign", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
