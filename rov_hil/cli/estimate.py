"""`hil estimate added-mass`: added mass and inertia from geometry, beside the vehicle file's values."""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

from rov_hil.cli.command import Rule, declare
from rov_hil.cli.options import InputFile, OutputFile
from rov_hil.cli.paths import os_errors
from rov_hil.errors import UserError
from rov_hil.files import write_atomic
from rov_hil.identify.added_mass import (
    ADDED_MASS_KEYS,
    COMPONENT_COLUMNS,
    MAX_COMPONENT_COUNT,
    TRANSLATIONAL_AXES,
    Component,
    estimate_added_mass,
)
from rov_hil.identify.datafiles import read_table
from rov_hil.model.vehicle import load_vehicle


@dataclass(frozen=True)
class AddedMassConfig:
    vehicle: Path | None = None
    components: Path | None = None
    json: Path | str | None = None  # '-': standard output
    force: bool = False


RULES = (Rule("force", "--force replaces an existing --json: give one", only_with=("json",)),)


def register(subparsers) -> None:
    """Add `estimate added-mass` to the hil command."""
    parser = subparsers.add_parser(
        "estimate",
        help="estimate coefficients from the vehicle's geometry",
        description="Analytical coefficient estimates (paper Section 4.1).",
    )
    sub = parser.add_subparsers(dest="quantity", metavar="QUANTITY", required=True)
    added = sub.add_parser(
        "added-mass",
        help="added mass (eq. 13) and added inertia (half-inertia rule) beside the vehicle file",
        description="Added mass from the principal dimensions (paper eq. 13; the equal-volume ellipsoid"
        " for comparison) and added moments of inertia as half of Ix, Iy, Iz (paper Table 3).",
    )
    added.add_argument("--vehicle", type=InputFile("vehicle"), metavar="FILE",
                       help="vehicle file (default: the packaged AMC ROV-IV)")
    added.add_argument(
        "--components",
        type=InputFile("components CSV", (".csv",)),
        metavar="CSV",
        help="columns component,axis,a_m,b_m[,count]: each component's projected area normal to axis"
        " (surge, sway or heave), summed by eq. 13 as the paper does",
    )
    added.add_argument("--json", type=OutputFile("JSON", option="--json", stdout=True), metavar="OUT",
                       help="write the estimates as JSON ('-' for stdout)")
    added.add_argument("--force", action="store_true", help="replace an existing --json file")
    declare(added, AddedMassConfig, run_added_mass, RULES)


def _read_components(path: str) -> list[Component]:
    table = read_table(path, numeric=COMPONENT_COLUMNS, text=("component", "axis"), optional_text=("count",))
    out = []
    for i, line in enumerate(table.lines):
        count_cell = table.columns["count"][i] if "count" in table.columns else "1"
        try:
            count = int(count_cell or "1")
        except ValueError:
            raise UserError(f"{path} line {line}: column 'count' is not a whole number: {count_cell!r}") from None
        axis = table.columns["axis"][i].strip().lower()
        if axis not in TRANSLATIONAL_AXES:
            raise UserError(f"{path} line {line}: axis must be one of {', '.join(TRANSLATIONAL_AXES)}, got {axis!r}")
        a, b = table.columns["a_m"][i], table.columns["b_m"][i]
        if a <= 0 or b <= 0 or not 1 <= count <= MAX_COMPONENT_COUNT:
            raise UserError(f"{path} line {line}: dimensions must be positive and count in [1, {MAX_COMPONENT_COUNT}]")
        out.append(Component(table.columns["component"][i], axis, a, b, count))
    return out


def run_added_mass(config: AddedMassConfig) -> int:
    """Print the geometric estimates beside the file's values; optional JSON."""
    vehicle = load_vehicle(config.vehicle)
    components = _read_components(config.components) if config.components else None
    est = estimate_added_mass(vehicle, components)
    out = sys.stderr if config.json == "-" else sys.stdout
    print(f"added mass of {vehicle.name} ({vehicle.source})", file=out)
    print(
        f"  {'':<14} {'eq.13 envelope':>15} {'eq.13 components':>17} {'ellipsoid':>10} {'vehicle file':>13}", file=out
    )
    for i, axis in enumerate(TRANSLATIONAL_AXES):
        comp = est.components_kg.get(axis)
        comp_text = f"{comp:.4g}" if comp is not None else "-"
        print(
            f"  {ADDED_MASS_KEYS[i]:<14} {est.eq13_envelope_kg[i]:>15.4g} {comp_text:>17}"
            f" {est.ellipsoid_kg[i]:>10.4g} {est.file_values[i]:>13.4g}",
            file=out,
        )
    print(f"  {'':<14} {'half inertia':>15} {'':>17} {'':>10} {'vehicle file':>13}", file=out)
    for i in range(3):
        print(
            f"  {ADDED_MASS_KEYS[3 + i]:<14} {est.half_inertia_kg_m2[i]:>15.4g} {'':>17} {'':>10}"
            f" {est.file_values[3 + i]:>13.4g}",
            file=out,
        )
    print(
        "  eq. 13 on the envelope treats the vehicle as a solid block, an upper bound for an open frame;\n"
        "  the paper's Table 2 sums eq. 13 over its components (--components); the ellipsoid has the\n"
        "  envelope's proportions and the displaced volume.",
        file=out,
    )
    if config.json:
        text = json.dumps(est.as_json(), indent=2) + "\n"
        if config.json == "-":
            sys.stdout.write(text)
        else:
            with os_errors(config.json, "writing --json"):
                write_atomic(config.json, text)
            print(f"wrote {config.json}", file=out)
    return 0
