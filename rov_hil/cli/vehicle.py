"""`hil vehicle init NAME.toml`: an editable copy of the reference vehicle, and `hil vehicle show`.

The packaged vehicle file (AMC ROV-IV, rov_hil/vehicles/amc_rov_iv.toml) is never edited; a
vehicle of your own starts as a copy of it, every comment and provenance note included, which
`hil identify ... --vehicle NAME.toml --write` and `hil diagnose` then refine.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from rov_hil.cli.command import declare
from rov_hil.cli.options import InputFile, OutputFile
from rov_hil.cli.paths import os_errors
from rov_hil.files import write_atomic


@dataclass(frozen=True)
class InitConfig:
    file: Path
    name: str | None = None
    force: bool = False


@dataclass(frozen=True)
class ShowConfig:
    file: Path


def register(sub) -> None:
    p = sub.add_parser("vehicle", help="make and check vehicle files",
                       description="Vehicle files are TOML: mass, inertia, damping, thrusters, each value with "
                                   "its provenance in a comment.")
    vsub = p.add_subparsers(dest="vehicle_command", metavar="ACTION", required=True)
    init = vsub.add_parser("init", help="write an editable copy of the reference vehicle (AMC ROV-IV)",
                           description="Copy the packaged AMC ROV-IV vehicle file, comments included, to NAME.toml "
                                       "for you to edit (the packaged file itself is never edited).")
    init.add_argument("file", type=OutputFile("vehicle file", (".toml",)), metavar="NAME.toml",
                      help="the vehicle file to create")
    init.add_argument("--name", default=None, help="the vehicle's name in the file (default: NAME without .toml)")
    init.add_argument("--force", action="store_true", help="replace an existing file")
    declare(init, InitConfig, _init)
    show = vsub.add_parser("show", help="check a vehicle file and print its main values")
    show.add_argument("file", type=InputFile("vehicle"), metavar="VEHICLE.toml")
    declare(show, ShowConfig, _show)


def reference_text(name: str | None = None) -> str:
    """The packaged vehicle file's text, every comment kept, under a line saying where it came
    from; [vehicle] name replaced when a name is given."""
    import datetime
    import tomllib

    import tomlkit

    from rov_hil.model.vehicle import default_vehicle_path, vehicle_from_dict

    text = default_vehicle_path().read_text(encoding="utf-8")
    if name is not None:
        doc = tomlkit.parse(text)
        if "vehicle" in doc and "name" in doc["vehicle"]:
            doc["vehicle"]["name"] = name
        text = tomlkit.dumps(doc)
    head = (f"# Made by `hil vehicle init` on {datetime.date.today().isoformat()} from the packaged AMC ROV-IV file:\n"
            "# edit the values below for your vehicle, and keep each provenance comment true.\n#\n")
    text = head + text
    vehicle_from_dict(tomllib.loads(text), source="the new vehicle file")  # still a valid vehicle
    return text


def _init(config: InitConfig) -> int:
    text = reference_text(config.name if config.name is not None else config.file.stem)
    with os_errors(config.file, "writing the vehicle file"):
        write_atomic(config.file, text)
    print(f"vehicle file {config.file}: a copy of AMC ROV-IV to edit; use it with --vehicle {config.file}")
    return 0


def _show(config: ShowConfig) -> int:
    from rov_hil.model import load_vehicle

    v = load_vehicle(config.file)
    print(f"{v.name} ({os.fspath(config.file)}): mass {v.mass_kg:g} kg, buoyancy {v.buoyancy_N:g} N, "
          f"{len(v.thrusters)} thrusters, k {v.k_N_per_V:g} N/V, deadband {v.deadband_V:g} V, supply {v.supply_V:g} V")
    for name, values in v.effects.values.items():
        print(f"  effect {name}: " + ", ".join(f"{k}={x:g}" for k, x in values.items()))
    return 0
