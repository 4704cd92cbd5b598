"""`hil diagnose`: find where model and flight disagree, name the missing effect, add it."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

from rov_hil.cli.command import Rule, declare
from rov_hil.cli.options import WORKERS_MAX, InputFile, Number, OutputFile
from rov_hil.cli.paths import free_name, require_flight_log
from rov_hil.diagnose.report import REPORT_FILES
from rov_hil.model import load_vehicle

SEGMENT_MAX_S = 600.0


@dataclass(frozen=True)
class DiagnoseConfig:
    flight: Path
    vehicle: Path | None = None
    out: Path | None = None
    force: bool = False
    workers: int = 2
    segment_s: float | None = None
    no_rrd: bool = False
    system: int | None = None


RULES = (Rule("force", "--force replaces the report in an existing --out: give one (the default folder is always "
                       "a new name)", only_with=("out",)),)


def register(sub) -> None:
    p = sub.add_parser(
        "diagnose", help="name the effect the model misses in a flight log, and add it to the vehicle file",
        description="Replay a flight's thruster states through the model in short segments, measure the gap "
                    "on held-out segments, localise it, fit every effect of the library, name the one that "
                    "explains the flight (or none, or ambiguous), and write the augmented vehicle file.")
    p.add_argument("flight", type=InputFile("flight log", (".tlog",)), metavar="FLIGHT.tlog",
                   help="the flight log (.tlog)")
    p.add_argument("--vehicle", type=InputFile("vehicle"), default=None, metavar="VEHICLE.toml",
                   help="vehicle file of the nominal model (default AMC ROV-IV)")
    p.add_argument("--out", type=OutputFile("diagnosis folder", is_dir=True, holds=REPORT_FILES, option="--out"),
                   default=None, metavar="DIR",
                   help="output directory (default: FLIGHT-diagnosis next to the log, or the next free name when "
                        "an earlier diagnosis is there)")
    p.add_argument("--force", action="store_true", help="replace the report files of an earlier diagnosis in --out")
    p.add_argument("--workers", type=Number(int, at_least=1, at_most=WORKERS_MAX), default=2, metavar="N",
                   help="processes for the fits (default 2)")
    p.add_argument("--segment", dest="segment_s", type=Number(float, above=0.5, at_most=SEGMENT_MAX_S, unit="s"),
                   default=None, metavar="S", help="segment length in seconds (default 3)")
    p.add_argument("--no-rrd", action="store_true", help="skip the Rerun recording")
    p.add_argument("--system", type=Number(int, at_least=1, at_most=255), default=None, metavar="N",
                   help="the vehicle's MAVLink system id, where the log holds several (default: the autopilot "
                        "with the most ATTITUDE)")
    declare(p, DiagnoseConfig, run, RULES)


def run(config: DiagnoseConfig) -> int:
    from rov_hil.diagnose.report import write_report
    from rov_hil.diagnose.select import Verdict
    from rov_hil.diagnose.workflow import diagnose
    from rov_hil.link.flightlog import flight_wear, read_flight

    require_flight_log(config.flight)
    vehicle = load_vehicle(config.vehicle)
    out = config.out or free_name(config.flight.with_name(config.flight.stem + "-diagnosis"))
    segment = {} if config.segment_s is None else {"segment_s": config.segment_s}
    flight = read_flight(config.flight, system=config.system)  # once: the diagnosis and the wear both read it
    d = diagnose(config.flight, vehicle, flight=flight, workers=config.workers, **segment)
    if flight.pick.others:  # the log holds several vehicles: say which one was diagnosed
        print(f"hil diagnose: {config.flight}: {flight.describe()[-1]}", file=sys.stderr)
    for note in d.data.notes:
        print(f"hil diagnose: {config.flight}: {note}", file=sys.stderr)
    wear = flight_wear(flight, vehicle.relay_budget) if len(flight.servo) >= 2 else None
    js = write_report(d, out, rrd=not config.no_rrd, workers=config.workers, wear=wear)
    params = ", ".join(
        f"{k}={v['value']:.4g}"
        for k, v in js["parameters"].items()
        if v["revealed"] and not v.get("held_at_vehicle_value")
    )
    verdict = d.decision.effect + (f" ({params})" if params else "")
    if d.decision.effect == "ambiguous":
        verdict += f": {' or '.join(d.decision.tied)}"
    for f in js["further_effects"]:
        more = ", ".join(
            f"{k}={v['value']:.4g}"
            for k, v in f["parameters"].items()
            if v["revealed"] and not v.get("held_at_vehicle_value")
        )
        verdict += f" + {f['effect']}" + (f" ({more})" if more else "")
    if d.verdict is Verdict.UNEXPLAINED:
        verdict = f"unexplained ({d.headline})" + (f"; found {verdict}" if d.chosen is not None else "")
    elif d.verdict is Verdict.PARTIAL:
        verdict = f"partial: {verdict}; {d.left.split('; ', 1)[-1]}"
    print(
        f"{config.flight}: {verdict}; held-out gap {d.gap_before.total:.2f} -> {d.gap_after.total:.2f} x noise "
        f"[{d.timings_s.get('total_s', 0):.1f} s] -> {out}/report.md"
    )
    return 0
