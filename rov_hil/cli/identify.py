"""`hil identify thrust|drag`: vehicle coefficients from a thrust bench or a tank test.

Thin layer over rov_hil.identify: read the CSV, fit, report beside the vehicle file's values,
and only when everything succeeded write the JSON, the plot and (with --write) the vehicle
file, each whole or not at all (rov_hil.files.write_atomic).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rov_hil.cli.command import Rule, declare
from rov_hil.cli.options import InputFile, OutputFile
from rov_hil.cli.paths import check_output, os_errors
from rov_hil.errors import UserError
from rov_hil.files import write_atomic
from rov_hil.identify.datafiles import Table, read_table
from rov_hil.identify.drag import (
    DRAG_AXES,
    TANK_COLUMNS,
    axis_units,
    check_speed_signs,
    fit_drag,
    normalise_axes,
    quadratic_drag_coefficient,
)
from rov_hil.identify.plots import drag_figure, png_bytes, thrust_figure
from rov_hil.identify.thrust import BENCH_COLUMNS, ThrustFit, fit_thrust, fit_thrust_by_thruster
from rov_hil.identify.vehicle_write import provenance, updated_vehicle_text
from rov_hil.model.vehicle import Vehicle, load_vehicle

SOURCE_NAMES = {"experiment": "experiment", "exp": "experiment", "measured": "experiment", "cfd": "cfd"}


@dataclass(frozen=True)
class ThrustConfig:
    data: Path
    vehicle: Path | None = None
    write: bool = False
    json: Path | str | None = None  # '-': standard output
    plot: Path | None = None
    force: bool = False


@dataclass(frozen=True)
class DragConfig(ThrustConfig):
    source: str | None = None


RULES = (
    Rule("write", "--write needs --vehicle FILE (the packaged vehicle file is never edited; make your own with "
                  "hil vehicle init NAME.toml)", only_with=("vehicle",)),
    Rule("force", "--force replaces an existing --json or --plot: give one", only_with=("json", "plot")),
)


def register(subparsers) -> None:
    """Add `identify thrust` and `identify drag` to the hil command."""
    parser = subparsers.add_parser(
        "identify",
        help="fit thrust or damping coefficients from bench or tank data",
        description="Fit vehicle coefficients from a thrust bench or a tank test (paper Section 4).",
    )
    sub = parser.add_subparsers(dest="test", metavar="TEST", required=True)

    thrust = sub.add_parser(
        "thrust",
        help="thrust law (k, deadband, reverse ratio) from a thrust bench",
        description="Fit T = k*sign(V)*max(|V|-V0, 0) (times reverse_ratio for V < 0) to a CSV with"
        " columns voltage_V,thrust_N and optionally thruster.",
    )
    thrust.add_argument("data", type=InputFile("bench CSV", (".csv",)), metavar="BENCH.csv",
                        help="columns voltage_V,thrust_N[,thruster]")
    _common_options(thrust)
    declare(thrust, ThrustConfig, run_thrust, RULES)

    drag = sub.add_parser(
        "drag",
        help="linear and quadratic damping per axis from a tank test",
        description="Fit F = lin*s + quad*s|s| per axis to a CSV with columns axis,speed,force and"
        " optionally source (experiment or cfd). Linear axes in m/s and N, rotational in rad/s and N*m.",
    )
    drag.add_argument("data", type=InputFile("tank CSV", (".csv",)), metavar="TANK.csv",
                      help="columns axis,speed,force[,source]")
    _common_options(drag)
    drag.add_argument(
        "--source",
        choices=("experiment", "cfd", "all"),
        help="which rows to fit (default: experiment rows, or CFD rows when there are none)",
    )
    declare(drag, DragConfig, run_drag, RULES)


def _common_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--vehicle", type=InputFile("vehicle"), metavar="FILE",
                        help="vehicle file to compare with (and to --write)")
    parser.add_argument("--write", action="store_true",
                        help="write the fitted values into --vehicle FILE (your own copy: hil vehicle init)")
    parser.add_argument("--json", type=OutputFile("JSON", option="--json", stdout=True), metavar="OUT",
                        help="write the fit as JSON ('-' for stdout)")
    parser.add_argument("--plot", type=OutputFile("plot", (".png",), option="--plot"), metavar="OUT.png",
                        help="write a PNG of data and fit")
    parser.add_argument("--force", action="store_true", help="replace an existing --json / --plot file")


def _prepare(config: ThrustConfig) -> Vehicle:
    """Check the vehicle file --write edits in place (its job; the packaged one is never
    edited) before any work, and load the vehicle. rov_hil.cli.main has checked --json/--plot."""
    if config.write:
        check_output(config.vehicle, option="--write", replaces=True, inputs=[config.data])
    return load_vehicle(config.vehicle)


def _finish(config: ThrustConfig, payload: dict, figure, vehicle_text: str | None) -> None:
    """Write every output, all prepared beforehand so that an error leaves no file behind."""
    text = json.dumps(payload, indent=2) + "\n"
    png = png_bytes(figure) if config.plot else None
    if config.json == "-":
        sys.stdout.write(text)
    elif config.json:
        with os_errors(config.json, "writing --json"):
            write_atomic(config.json, text)
    if png is not None:
        with os_errors(config.plot, "writing --plot"):
            write_atomic(config.plot, png)
    if vehicle_text is not None:
        with os_errors(config.vehicle, "writing the vehicle file"):
            write_atomic(config.vehicle, vehicle_text)


def _out(config: ThrustConfig):
    # With --json - the JSON owns stdout; the human report goes to stderr so it can be piped.
    return sys.stderr if config.json == "-" else sys.stdout


def _row(name: str, est, file_value: float | None, digits: int = 5) -> str:
    lo, hi = est.ci95
    file_text = f"{file_value:.{digits}g}" if file_value is not None else "-"
    return f"  {name:<15} {est.value:<11.{digits}g} [{lo:.{digits}g}, {hi:.{digits}g}]".ljust(52) + f" {file_text}"


def _thrust_report(fit: ThrustFit, vehicle: Vehicle, label: str, out) -> None:
    print(
        f"{label}: {fit.n_points} points, {fit.n_above_deadband} outside the deadband,"
        f" rms residual {fit.rms_residual_N:.3g} N",
        file=out,
    )
    print(f"  {'':<15} {'fitted':<11} {'95% interval':<24} vehicle file", file=out)
    print(_row("k_N_per_V", fit.k_N_per_V, vehicle.k_N_per_V), file=out)
    print(_row("deadband_V", fit.deadband_V, vehicle.deadband_V), file=out)
    if fit.reverse_ratio is not None:
        print(_row("reverse_ratio", fit.reverse_ratio, vehicle.reverse_ratio), file=out)


def run_thrust(config: ThrustConfig) -> int:
    """Fit the thrust law to a bench CSV; report, plot, write JSON and vehicle file as asked."""
    vehicle = _prepare(config)
    table = read_table(config.data, numeric=BENCH_COLUMNS, optional_text=("thruster",))
    where = str(config.data)
    volts = np.array(table.columns["voltage_V"])
    thrust = np.array(table.columns["thrust_N"])
    out = _out(config)
    if "thruster" in table.columns:
        names = table.columns["thruster"]
        fits = fit_thrust_by_thruster(volts, thrust, names, where=where)
        masks = {name: np.array([n == name for n in names]) for name in fits}
        data = {name: (volts[m], thrust[m]) for name, m in masks.items()}
        payload = {name: fit.as_json() for name, fit in fits.items()}
    else:
        fits = {"": fit_thrust(volts, thrust, where=where)}
        data = {"": (volts, thrust)}
        payload = fits[""].as_json()
    for name, fit in fits.items():
        _thrust_report(fit, vehicle, f"thrust fit of {where}" + (f", thruster {name}" if name else ""), out)

    vehicle_text = None
    updates: dict = {}
    if config.write:
        # The vehicle file holds one law for all thrusters: with a thruster column, the law
        # written is the fit of all rows together (each thruster's own is in the report/JSON).
        written = fits[""] if "" in fits else fit_thrust(volts, thrust, where=where)
        if "" not in fits:
            _thrust_report(written, vehicle, f"thrust fit of {where}, all thrusters together (written)", out)
        updates = {("thrusters", key): value for key, value in written.vehicle_values().items()}
        vehicle_text = _vehicle_update(config.vehicle, updates, provenance("measured", config.data))
    figure = thrust_figure(data, fits, f"Thrust against supply voltage: {Path(where).name}") if config.plot else None
    _finish(config, payload, figure, vehicle_text)
    _report_written(config, out, "[thrusters] " + ", ".join(k for (_, k) in updates))
    return 0


def _vehicle_update(path: str, updates: dict, comment: str) -> str:
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise UserError(f"{path}: cannot read vehicle file ({exc.strerror})") from None
    return updated_vehicle_text(text, updates, comment, source=str(path))


def _report_written(config: ThrustConfig, out, keys: str) -> None:
    if config.json and config.json != "-":
        print(f"wrote {config.json}", file=out)
    if config.plot:
        print(f"wrote {config.plot}", file=out)
    if config.write:
        print(f"wrote {config.vehicle}: {keys}", file=out)


def _sources(table: Table, where: str) -> list[str]:
    if "source" not in table.columns:
        return ["experiment"] * len(table)
    out = []
    for cell, line in zip(table.columns["source"], table.lines):
        name = SOURCE_NAMES.get(cell.strip().lower())
        if name is None:
            raise UserError(f"{where} line {line}: source must be 'experiment' or 'cfd', got {cell!r}")
        out.append(name)
    return out


def run_drag(config: DragConfig) -> int:
    """Fit damping per axis to a tank CSV; report with drag coefficients, plot, write as asked."""
    vehicle = _prepare(config)
    table = read_table(config.data, numeric=TANK_COLUMNS, text=("axis",), optional_text=("source",))
    where = str(config.data)
    if len(table) == 0:
        raise UserError(f"{where}: no data rows")
    axes = np.array(normalise_axes(table.columns["axis"], table.lines, where), dtype=object)
    sources = np.array(_sources(table, where), dtype=object)
    speed = np.array(table.columns["speed"])
    force = np.array(table.columns["force"])
    lines = np.array(table.lines)
    check_speed_signs(list(axes), speed, list(lines), where)

    chosen = config.source or ("experiment" if np.any(sources == "experiment") else "cfd")
    use = np.ones(len(table), bool) if chosen == "all" else sources == chosen
    if not np.any(use):
        other = "cfd" if chosen == "experiment" else "experiment"
        raise UserError(f"{where}: no {chosen} rows to fit (try --source {other} or --source all)")
    fits = fit_drag(list(axes[use]), speed[use], force[use], list(lines[use]), where=where)
    out = _out(config)
    label = {"experiment": "experiment", "cfd": "CFD", "all": "experiment and CFD"}[chosen]
    print(f"drag fit of {where} ({label} rows): F = lin*s + quad*s|s| per axis", file=out)
    print(f"  {'':<15} {'fitted':<11} {'95% interval':<24} vehicle file", file=out)
    for axis, fit in fits.items():
        i = list(DRAG_AXES).index(axis)
        lin_key, quad_key = DRAG_AXES[axis]
        speed_unit, _, _ = axis_units(axis)
        cd = quadratic_drag_coefficient(vehicle, fit)
        name = "Cm" if axis in ("roll", "pitch", "yaw") else "Cd"
        print(
            f" {axis}: {fit.n_points} points, rms residual {fit.rms_residual:.3g},"
            f" {name} (quadratic term) {cd.value:.3g} [{cd.ci95[0]:.3g}, {cd.ci95[1]:.3g}]",
            file=out,
        )
        print(_row(lin_key, fit.linear, vehicle.damping_linear[i]), file=out)
        print(_row(quad_key, fit.quadratic, vehicle.damping_quadratic[i]), file=out)
        for term in fit.held_at_zero:
            print(f"  note: the {term} term would fit negative; held at 0", file=out)
    for axis in dict.fromkeys(axes[~use]):
        if axis not in fits:
            print(f" {axis}: only in rows not fitted (see --source), not fitted", file=out)

    vehicle_text = None
    updates: dict = {}
    if config.write:
        kind = {"experiment": "measured", "cfd": "CFD", "all": "measured and CFD"}[chosen]
        for axis, fit in fits.items():
            lin_key, quad_key = DRAG_AXES[axis]
            updates[("damping", "linear", lin_key)] = fit.linear.value
            updates[("damping", "quadratic", quad_key)] = fit.quadratic.value
        vehicle_text = _vehicle_update(config.vehicle, updates, provenance(kind, config.data))
    figure = None
    if config.plot:
        data = {}
        for axis in fits:
            per_source = {}
            for source in ("experiment", "cfd"):
                m = (axes == axis) & (sources == source)
                if np.any(m):
                    per_source[source] = (speed[m], force[m])
            data[axis] = per_source
        figure = drag_figure(vehicle, data, fits, f"Drag against flow speed: {Path(where).name}")
    payload = {axis: fit.as_json() for axis, fit in fits.items()}
    _finish(config, payload, figure, vehicle_text)
    _report_written(config, out, ", ".join(k[-1] for k in updates))
    return 0
