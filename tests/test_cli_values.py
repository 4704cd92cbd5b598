"""Numbers inside the files a command reads are bounded where they enter, as its arguments are.

Every number of a vehicle file, a sweep spec, a gamepad mapping, a mission file and a bench,
tank or components CSV is found from the file itself (the packaged vehicle and mapping, the
spec's declared tables, a valid mission and CSVs), and Hypothesis puts an extreme value in
it: 1e308 and beyond, NaN, infinities, integers of 30 and 400 digits, of either sign. Each is
refused in one line naming the file's key (or line and column), exit 2, nothing made. A
sweep's --check refuses exactly what its run refuses, and a lawnmower mission written from
any arguments in their ranges is one `hil mission show` accepts.
"""

from __future__ import annotations

import math
import tomllib
from importlib import resources
from pathlib import Path

import pytest
import tomlkit
from cli_harness import BENCH_CSV, COMPONENTS_CSV, TANK_CSV, assert_refused, quiet, refused_in, run_in_process, snapshot
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rov_hil.campaign.spec import MISSION_KEYS, SUCCESS_KEYS, SWEEP_NUMBERS
from rov_hil.cli.main import main
from rov_hil.model.vehicle import default_vehicle_path

# Beyond every range any file of the project allows (the widest: 1e12 rated relay operations).
EXTREME = st.one_of(
    st.sampled_from([1e308, -1e308, math.nan, math.inf, -math.inf, 10**30, -(10**30), 10**400, -(10**400)]),
    st.floats(min_value=1e13, allow_infinity=True),
    st.floats(max_value=-1e13, allow_infinity=True),
    st.integers(min_value=10**13, max_value=10**40),
)
DRAWS = settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def numeric_paths(node, path=()):
    """Every path to a number in a parsed TOML document (list items by index)."""
    if isinstance(node, dict):
        for key, value in node.items():
            yield from numeric_paths(value, (*path, key))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield from numeric_paths(value, (*path, i))
    elif isinstance(node, (int, float)) and not isinstance(node, bool):
        yield path


def with_value(text: str, path: tuple, value) -> str:
    """The TOML text with the number at path replaced (comments and layout kept)."""
    doc = tomlkit.parse(text)
    node = doc
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = value
    return tomlkit.dumps(doc)


def key_named(path: tuple) -> str:
    return next(str(p) for p in reversed(path) if isinstance(p, str))


@pytest.fixture()
def workdir(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return tmp_path


# --- vehicle files -------------------------------------------------------------------------

VEHICLE_TEXT = default_vehicle_path().read_text(encoding="utf-8")
VEHICLE_PATHS = list(numeric_paths(tomllib.loads(VEHICLE_TEXT)))


@pytest.mark.parametrize("path", VEHICLE_PATHS, ids=[".".join(map(str, p)) for p in VEHICLE_PATHS])
@DRAWS
@given(value=EXTREME)
def test_every_number_of_a_vehicle_file_is_bounded(path, value, tmp_path_factory):
    root = tmp_path_factory.mktemp("vehicle")
    vehicle = root / "v.toml"
    vehicle.write_text(with_value(VEHICLE_TEXT, path, value))
    refused_in(root, ["vehicle", "show", str(vehicle)], [f"'{key_named(path)}'"])


def test_a_vehicle_refused_by_show_is_refused_by_every_command_the_same_way(workdir):
    vehicle = workdir / "v.toml"
    vehicle.write_text(with_value(VEHICLE_TEXT, ("rigid_body", "mass_kg"), 1e308))
    lines = []
    for argv in (["vehicle", "show", str(vehicle)], ["sim", "--vehicle", str(vehicle), "--out", "f.tlog"],
                 ["run", "--sim", "--headless", "--vehicle", str(vehicle)]):
        before = snapshot(workdir)
        code, err = run_in_process(argv)
        assert_refused(argv, workdir, ["'mass_kg' in [rigid_body]"], code, err, before)
        lines.append(err.strip().split(": ", 1)[1])
    assert len(set(lines)) == 1, lines


# --- sweep specs ---------------------------------------------------------------------------

RANDOM_SPEC = """[sweep]
manoeuvre = "survey"
samples = 2
duration_s = 30.0
dt_s = 0.005
seed = 1
vehicles_per_task = 2

[vary]
"current.east_m_s" = { min = -0.1, max = 0.1 }

[mission]
lanes = 2
lane_length_m = 4.0
lane_spacing_m = 1.0
depth_m = 1.0
speed_m_s = 0.4
heading_deg = 0.0
acceptance_radius_m = 0.5

[success]
max_time_s = 100.0
max_cross_track_m = 1.0
max_depth_rmse_m = 0.5
"""
GRID_SPEC = """[sweep]
manoeuvre = "survey"
draw = "grid"
repeats = 1
duration_s = 30.0

[vary]
"current.east_m_s" = { min = -0.1, max = 0.1, steps = 2 }
"current.north_m_s" = { values = [0.0, 0.05] }
"""
SPEC_PATHS = (
    [(RANDOM_SPEC, ("sweep", k)) for k in SWEEP_NUMBERS if k != "repeats"]
    + [(GRID_SPEC, ("sweep", "repeats"))]
    + [(RANDOM_SPEC, ("mission", k)) for k in MISSION_KEYS]
    + [(RANDOM_SPEC, ("success", k)) for k in SUCCESS_KEYS]
    + [(RANDOM_SPEC, ("vary", "current.east_m_s", k)) for k in ("min", "max")]
    + [(GRID_SPEC, ("vary", "current.east_m_s", "steps")), (GRID_SPEC, ("vary", "current.north_m_s", "values", 0))]
)


def test_the_spec_keys_drawn_are_every_number_the_specs_hold():
    def keys(paths):
        return {(p[0], key_named(p)) for p in paths}

    found = keys(p for text in (RANDOM_SPEC, GRID_SPEC) for p in numeric_paths(tomllib.loads(text)))
    assert found == keys(p for _, p in SPEC_PATHS)


def sweep_refusal(root: Path, spec: Path, names: list[str]) -> str:
    """`campaign sweep --check` and the real run refuse the spec with the same line; that line."""
    out = root / "sweep-out"
    lines = []
    for extra in (["--check"], []):
        argv = ["campaign", "sweep", str(spec), "--out", str(out), *extra]
        before = snapshot(root)
        code, err = run_in_process(argv)
        assert_refused(argv, root, names, code, err, before)
        lines.append(err.strip())
    assert lines[0] == lines[1], f"--check and the run refuse differently: {lines}"
    return lines[0]


@pytest.mark.parametrize("text,path", SPEC_PATHS, ids=[".".join(map(str, p)) for _, p in SPEC_PATHS])
@DRAWS
@given(value=EXTREME)
def test_every_number_of_a_sweep_spec_is_bounded_and_check_refuses_what_the_run_refuses(text, path, value,
                                                                                       tmp_path_factory):
    root = tmp_path_factory.mktemp("spec")
    spec = root / "spec.toml"
    spec.write_text(with_value(text, path, value))
    line = sweep_refusal(root, spec, [key_named(path)])
    assert "spec.toml" in line


@pytest.mark.parametrize("broken, names", [
    ("seed = -1", ["[sweep] seed", "spec.toml"]),
    ('vehicle = "v.toml"', ["[sweep] vehicle 'v.toml'", "mass_kg"]),
    ('vehicle = "no-such.toml"', ["no such vehicle file"]),
])
def test_check_refuses_the_vehicle_and_seed_the_run_refuses(broken, names, workdir):
    (workdir / "v.toml").write_text(with_value(VEHICLE_TEXT, ("rigid_body", "mass_kg"), 1e308))
    spec = workdir / "spec.toml"
    spec.write_text(RANDOM_SPEC.replace("seed = 1", broken))
    line = sweep_refusal(workdir, spec, names)
    assert all(n in line for n in names), line


# --- gamepad mappings ----------------------------------------------------------------------

MAPPING_TEXT = (resources.files("rov_hil.console.gamepad") / "default.toml").read_text(encoding="utf-8")
MAPPING_PATHS = list(numeric_paths(tomllib.loads(MAPPING_TEXT)))


def test_the_mapping_has_numbers_to_draw():
    assert {p[-1] for p in MAPPING_PATHS} == {"deadzone", "expo"}


@pytest.mark.parametrize("path", MAPPING_PATHS, ids=[".".join(map(str, p)) for p in MAPPING_PATHS])
@DRAWS
@given(value=EXTREME)
def test_every_number_of_a_gamepad_mapping_is_bounded(path, value, tmp_path_factory):
    root = tmp_path_factory.mktemp("mapping")
    mapping = root / "pad.toml"
    mapping.write_text(with_value(MAPPING_TEXT, path, value))
    refused_in(root, ["run", "--port", str(root / "no-such-port"), "--gamepad-map", str(mapping)],
               [".".join(map(str, path))])


# --- missions ------------------------------------------------------------------------------

MISSION_TEXT = """[mission]
name = "two"
speed_m_s = 0.5
acceptance_radius_m = 0.5

[[waypoint]]
north_m = 0.0
east_m = 0.0
depth_m = 1.0
speed_m_s = 0.4
acceptance_radius_m = 0.5

[[waypoint]]
north_m = 5.0
east_m = 1.0
depth_m = 1.5
"""
MISSION_PATHS = list(numeric_paths(tomllib.loads(MISSION_TEXT)))


@pytest.mark.parametrize("path", MISSION_PATHS, ids=[".".join(map(str, p)) for p in MISSION_PATHS])
@DRAWS
@given(value=EXTREME)
def test_every_number_of_a_mission_file_is_bounded(path, value, tmp_path_factory):
    root = tmp_path_factory.mktemp("mission")
    mission = root / "m.toml"
    mission.write_text(with_value(MISSION_TEXT, path, value))
    refused_in(root, ["mission", "show", str(mission)], [f"{key_named(path)} in "])


def _in_range(kind, lo, hi):
    return st.integers(int(lo), int(hi)) if kind is int else st.floats(lo, hi, allow_nan=False)


def _lawnmower_arguments():
    from cli_harness import LEAVES, action_for

    parser = LEAVES[("mission", "lawnmower")]
    drawn = {}
    for dest in ("lanes", "lane_length_m", "spacing_m", "depth_m", "speed_m_s", "heading_deg", "origin_m"):
        a = action_for(parser, dest)
        t = a.type
        one = _in_range(t.kind, t.at_least, t.at_most)
        drawn[a.option_strings[0]] = st.lists(one, min_size=2, max_size=2) if a.nargs == 2 else one.map(lambda v: [v])
    return st.fixed_dictionaries(drawn)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(arguments=_lawnmower_arguments())
def test_a_lawnmower_written_from_arguments_in_range_is_a_mission_show_accepts(arguments, tmp_path_factory):
    """Garbage in is refused; what is written can be read back and flown, never garbage out."""
    root = tmp_path_factory.mktemp("lawnmower")
    out = root / "m.toml"
    argv = ["mission", "lawnmower", "--out", str(out)]
    for option, values in arguments.items():
        argv += [option, *(repr(v) for v in values)]
    before = snapshot(root)
    code, err = run_in_process(argv)
    if code == 0:
        with quiet():
            assert main(["mission", "show", str(out)]) == 0
    else:
        assert_refused(argv, root, ["--out", "waypoint"], code, err, before)


# --- bench, tank and components tables -----------------------------------------------------

CSV_CASES = [
    (["identify", "thrust"], "bench.csv", BENCH_CSV, ("voltage_V", "thrust_N")),
    (["identify", "drag"], "tank.csv", TANK_CSV, ("speed", "force")),
    (["estimate", "added-mass", "--components"], "parts.csv", COMPONENTS_CSV, ("a_m", "b_m")),
]


@pytest.mark.parametrize("argv,name,text,column", [(a, n, t, c) for a, n, t, cols in CSV_CASES for c in cols],
                         ids=[f"{' '.join(a)} {c}" for a, _, _, cols in CSV_CASES for c in cols])
@DRAWS
@given(value=EXTREME)
def test_every_number_of_a_data_table_is_bounded(argv, name, text, column, value, tmp_path_factory):
    root = tmp_path_factory.mktemp("csv")
    lines = text.splitlines()
    header = lines[0].split(",")
    row = lines[2].split(",")
    row[header.index(column)] = repr(value) if isinstance(value, float) else str(value)
    lines[2] = ",".join(row)
    table = root / name
    table.write_text("\n".join(lines) + "\n")
    refused_in(root, [*argv, str(table)], [f"line 3: column '{column}'"])


def test_the_issue_s_tracebacks_are_one_line_now(workdir):
    """hil sim --duration 1e308, --baud 99999999999 (run, mission upload), drag speeds of 1e200,
    hil run --speed 1e308: each refused before anything starts."""
    tank = workdir / "tank.csv"
    tank.write_text(TANK_CSV.replace("surge,0.10,", "surge,1e200,"))
    mission = workdir / "m.toml"
    mission.write_text(MISSION_TEXT)
    for argv, names in (
        (["sim", "--duration", "1e308", "--out", "f.tlog"], ["--duration"]),
        (["run", "--sim", "--baud", "99999999999"], ["--baud"]),
        (["mission", "upload", str(mission), "--port", "/dev/null", "--baud", "99999999999"], ["--baud"]),
        (["identify", "drag", str(tank)], ["column 'speed'"]),
        (["run", "--sim", "--headless", "--speed", "1e308"], ["--speed"]),
    ):
        refused_in(workdir, argv, names)
