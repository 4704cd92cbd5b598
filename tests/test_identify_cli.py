"""`hil identify thrust|drag` and `hil estimate added-mass` through the real command line."""

from __future__ import annotations

import datetime as dt
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rov_hil.cli.main import main
from rov_hil.model.vehicle import default_vehicle_path, load_vehicle

TODAY = dt.date.today().isoformat()


@pytest.fixture
def vehicle_copy(tmp_path) -> Path:
    """A copy of the packaged vehicle file to write into (the packaged one is never edited)."""
    path = tmp_path / "rov.toml"
    shutil.copyfile(default_vehicle_path(), path)
    return path


def write_bench(path: Path, k=0.373, deadband=2.0, ratio=0.8, thrusters=None, noise=0.005, seed=0) -> Path:
    rng = np.random.default_rng(seed)
    volts = np.concatenate([np.linspace(-12, -0.5, 24), np.linspace(0.0, 12, 49)])
    rows = ["voltage_V,thrust_N" + (",thruster" if thrusters else "")]
    for name, gain in (thrusters or {"": 1.0}).items():
        excess = np.maximum(np.abs(volts) - deadband, 0)
        thrust = gain * k * np.where(volts < 0, -ratio, 1.0) * excess + rng.normal(0, noise, volts.size)
        rows += [f"{v:.4f},{t:.5f}" + (f",{name}" if thrusters else "") for v, t in zip(volts, thrust)]
    path.write_text("\n".join(rows) + "\n")
    return path


DRAG_TRUTH = {"surge": (1.2, 11.0), "sway": (1.6, 17.0), "heave": (2.5, 28.0), "yaw": (0.06, 0.25)}


def write_tank(path: Path, noise=0.0002, seed=0) -> Path:
    rng = np.random.default_rng(seed)
    rows = ["axis,speed,force,source"]
    for axis, (lin, quad) in DRAG_TRUTH.items():
        speed = np.linspace(0.05, 2.0 if axis == "yaw" else 1.0, 40)
        force = lin * speed + quad * speed**2
        measured = force + rng.normal(0, noise * force.max(), speed.size)
        rows += [f"{axis},{s:.4f},{f:.6f},experiment" for s, f in zip(speed, measured)]
        rows += [f"{axis},{s:.4f},{1.08 * f:.6f},CFD" for s, f in zip(speed[::4], force[::4])]
    path.write_text("\n".join(rows) + "\n")
    return path


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_thrust_write_then_load_gives_the_fitted_values_and_keeps_comments(tmp_path, vehicle_copy, capsys):
    bench = write_bench(tmp_path / "BENCH.csv")
    before = vehicle_copy.read_text().splitlines()
    code, out, err = run(["identify", "thrust", bench, "--vehicle", vehicle_copy, "--write"], capsys)
    assert code == 0, err
    vehicle = load_vehicle(vehicle_copy)
    assert vehicle.k_N_per_V == pytest.approx(0.373, rel=0.03)
    assert vehicle.deadband_V == pytest.approx(2.0, rel=0.03)
    assert vehicle.reverse_ratio == pytest.approx(0.8, rel=0.03)
    after = vehicle_copy.read_text().splitlines()
    assert len(after) == len(before)
    changed = [(b, a) for b, a in zip(before, after) if b != a]
    assert [a.split("=")[0].strip() for _, a in changed] == ["k_N_per_V", "deadband_V", "reverse_ratio"]
    for old, new in changed:
        assert new.endswith(f"# measured: BENCH.csv, {TODAY}")
        assert new.index("#") == old.index("#")  # the provenance column stays aligned
    assert "k_N_per_V" in out and "0.373" in out  # the file's value shown beside the fit


def test_drag_write_then_load_gives_the_fitted_damping(tmp_path, vehicle_copy, capsys):
    tank = write_tank(tmp_path / "TANK.csv")
    code, out, err = run(["identify", "drag", tank, "--vehicle", vehicle_copy, "--write"], capsys)
    assert code == 0, err
    vehicle = load_vehicle(vehicle_copy)
    for i, axis in enumerate(("surge", "sway", "heave", "roll", "pitch", "yaw")):
        if axis in DRAG_TRUTH:
            lin, quad = DRAG_TRUTH[axis]
            assert vehicle.damping_linear[i] == pytest.approx(lin, rel=0.03), axis
            assert vehicle.damping_quadratic[i] == pytest.approx(quad, rel=0.03), axis
    original = load_vehicle()
    assert vehicle.damping_linear[3] == original.damping_linear[3]  # roll untouched: no roll data
    text = vehicle_copy.read_text()
    assert f"# measured: TANK.csv, {TODAY}" in text
    assert "# estimate: strip theory on the frame" in text  # Kpp's comment kept


def test_drag_from_cfd_rows_is_recorded_as_cfd(tmp_path, vehicle_copy, capsys):
    tank = write_tank(tmp_path / "TANK.csv")
    code, _, err = run(["identify", "drag", tank, "--source", "cfd", "--vehicle", vehicle_copy, "--write"], capsys)
    assert code == 0, err
    assert f"# CFD: TANK.csv, {TODAY}" in vehicle_copy.read_text()
    assert load_vehicle(vehicle_copy).damping_quadratic[0] == pytest.approx(1.08 * 11.0, rel=0.01)


def test_thrust_json_names_values_as_the_vehicle_file_with_intervals(tmp_path, capsys):
    bench = write_bench(tmp_path / "BENCH.csv")
    out_json = tmp_path / "fit.json"
    code, _, err = run(["identify", "thrust", bench, "--json", out_json], capsys)
    assert code == 0, err
    doc = json.loads(out_json.read_text())
    assert set(doc) == {"k_N_per_V", "deadband_V", "reverse_ratio"}
    truth = {"k_N_per_V": 0.373, "deadband_V": 2.0, "reverse_ratio": 0.8}
    for key, entry in doc.items():
        lo, hi = entry["ci95"]
        assert lo <= truth[key] <= hi
        assert entry["value"] == pytest.approx(truth[key], rel=0.03)


def test_thrust_json_is_keyed_by_thruster_when_the_bench_names_them(tmp_path, capsys):
    bench = write_bench(tmp_path / "BENCH.csv", thrusters={"port": 1.0, "starboard": 0.9, "vertical": 1.1})
    code, out, err = run(["identify", "thrust", bench, "--json", "-"], capsys)
    assert code == 0, err
    doc = json.loads(out)  # with --json - the JSON alone is on stdout
    assert list(doc) == ["port", "starboard", "vertical"]
    assert doc["starboard"]["k_N_per_V"]["value"] == pytest.approx(0.9 * 0.373, rel=0.03)
    assert "thruster vertical" in err


def test_drag_json_has_linear_and_quadratic_per_axis(tmp_path, capsys):
    tank = write_tank(tmp_path / "TANK.csv")
    code, out, err = run(["identify", "drag", tank, "--json", "-"], capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert list(doc) == list(DRAG_TRUTH)
    for axis, (lin, quad) in DRAG_TRUTH.items():
        assert set(doc[axis]) == {"linear", "quadratic"}
        assert doc[axis]["linear"]["ci95"][0] <= lin <= doc[axis]["linear"]["ci95"][1]
        assert doc[axis]["quadratic"]["value"] == pytest.approx(quad, rel=0.03)


@pytest.mark.parametrize("kind", ["thrust", "drag"])
def test_plot_is_a_png_with_content(tmp_path, kind, capsys):
    data = write_bench(tmp_path / "d.csv") if kind == "thrust" else write_tank(tmp_path / "d.csv")
    png = tmp_path / "fit.png"
    code, _, err = run(["identify", kind, data, "--plot", png], capsys)
    assert code == 0, err
    blob = png.read_bytes()
    assert blob.startswith(b"\x89PNG\r\n\x1a\n") and len(blob) > 20_000


def test_estimate_added_mass_shows_half_inertia_beside_the_file(vehicle_copy, tmp_path, capsys):
    out_json = tmp_path / "am.json"
    code, out, err = run(["estimate", "added-mass", "--vehicle", vehicle_copy, "--json", out_json], capsys)
    assert code == 0, err
    k_line = next(line for line in out.splitlines() if line.strip().startswith("K_pdot_kg_m2"))
    assert "0.03354" in k_line and "0.0335" in k_line.split()[-1]
    x_line = next(line for line in out.splitlines() if line.strip().startswith("X_udot_kg"))
    assert x_line.split()[-1] == "1.251"
    assert json.loads(out_json.read_text())["N_rdot_kg_m2"]["half_inertia"] == pytest.approx(0.025206663)


def test_estimate_added_mass_sums_listed_components(tmp_path, capsys):
    comps = tmp_path / "components.csv"
    comps.write_text("component,axis,a_m,b_m,count\nfloat,surge,0.1,0.3,2\npipe,sway,0.02,0.48,4\n")
    code, out, err = run(["estimate", "added-mass", "--components", comps, "--json", "-"], capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert doc["X_udot_kg"]["eq13_components"] == pytest.approx(2 * 4 / 3 * 1000 * np.pi * 0.05**2 * 0.15**2 / 0.2)
    assert "eq13_components" not in doc["Z_wdot_kg"]


def test_the_installed_entry_point_runs_identify(tmp_path):
    bench = write_bench(tmp_path / "BENCH.csv")
    proc = subprocess.run(
        [sys.executable, "-m", "rov_hil.cli.main", "identify", "thrust", str(bench), "--json", "-"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["k_N_per_V"]["value"] == pytest.approx(0.373, rel=0.03)


# --- bad input: one clear line, exit 2, no file written --------------------------------------


def _bench_rows(tmp_path, text):
    path = tmp_path / "BENCH.csv"
    path.write_text(text)
    return path


BAD_THRUST = {
    "missing column": ("voltage_V,thrust\n1,0\n", "missing column 'thrust_N'"),
    "non-numeric cell": (
        "voltage_V,thrust_N\n4,0.75\n6,abc\n8,2.2\n10,3.0\n12,3.7\n",
        "line 3: column 'thrust_N' is not a number",
    ),
    "too few points": ("voltage_V,thrust_N\n4,0.75\n8,2.24\n12,3.73\n", "need at least 4"),
    "all inside the deadband": (
        "voltage_V,thrust_N\n" + "".join(f"{v / 10:.1f},0.0\n" for v in range(20)),
        "inside the deadband",
    ),
}


@pytest.mark.parametrize("case", list(BAD_THRUST))
def test_bad_bench_data_is_one_line_and_writes_nothing(tmp_path, vehicle_copy, case, capsys):
    text, expected = BAD_THRUST[case]
    bench = _bench_rows(tmp_path, text)
    before = vehicle_copy.read_bytes()
    out_json, png = tmp_path / "fit.json", tmp_path / "fit.png"
    code, _, err = run(
        ["identify", "thrust", bench, "--vehicle", vehicle_copy, "--write", "--json", out_json, "--plot", png], capsys
    )
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("hil identify: ") and expected in err
    assert vehicle_copy.read_bytes() == before
    assert not out_json.exists() and not png.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["BENCH.csv", "rov.toml"]  # no temp files left


def test_negative_speed_on_a_positive_axis_is_one_line_and_writes_nothing(tmp_path, vehicle_copy, capsys):
    tank = write_tank(tmp_path / "TANK.csv")
    lines = tank.read_text().splitlines()
    axis, speed, force, source = lines[6].split(",")
    lines[6] = ",".join([axis, "-" + speed, force, source])
    tank.write_text("\n".join(lines) + "\n")
    before = vehicle_copy.read_bytes()
    out_json = tmp_path / "fit.json"
    code, _, err = run(["identify", "drag", tank, "--vehicle", vehicle_copy, "--write", "--json", out_json], capsys)
    assert code == 2
    assert err.count("\n") == 1 and "line 7" in err and "negative speed" in err
    assert vehicle_copy.read_bytes() == before and not out_json.exists()


@pytest.mark.parametrize(
    "text, expected",
    [
        ("axis,speed\nsurge,0.1\n", "missing column 'force'"),
        ("axis,speed,force\nsurge,0.1,0.2\nsurge,fast,1.0\n", "line 3: column 'speed' is not a number"),
        ("axis,speed,force\nsurge,0.2,0.6\nsurge,0.4,2.2\n", "need at least 3"),
        ("axis,speed,force,source\nsurge,0.2,0.6,tank\n", "source must be 'experiment' or 'cfd'"),
    ],
)
def test_bad_tank_data_is_one_line(tmp_path, text, expected, capsys):
    tank = tmp_path / "TANK.csv"
    tank.write_text(text)
    code, _, err = run(["identify", "drag", tank], capsys)
    assert code == 2 and err.count("\n") == 1 and expected in err


def test_write_needs_an_explicit_vehicle_file(tmp_path, capsys):
    bench = write_bench(tmp_path / "BENCH.csv")
    packaged = default_vehicle_path().read_bytes()
    code, _, err = run(["identify", "thrust", bench, "--write"], capsys)
    assert code == 2 and "--write needs --vehicle" in err
    assert default_vehicle_path().read_bytes() == packaged


def test_a_fit_the_vehicle_file_would_refuse_is_not_written(tmp_path, vehicle_copy, capsys):
    # The vehicle file allows reverse_ratio up to 2; a bench showing 2.5 fits fine but the file
    # would no longer load, so nothing is written.
    before = vehicle_copy.read_bytes()
    bench = write_bench(tmp_path / "B.csv", ratio=2.5)
    code, _, err = run(["identify", "thrust", bench, "--vehicle", vehicle_copy, "--write"], capsys)
    assert code == 2 and "not written" in err and "reverse_ratio" in err and err.count("\n") == 1
    assert vehicle_copy.read_bytes() == before


def test_an_invalid_vehicle_file_is_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[vehicle]\nname = 3\n")
    code, _, err = run(["identify", "thrust", write_bench(tmp_path / "B.csv"), "--vehicle", bad], capsys)
    assert code == 2 and err.startswith("hil identify: ") and err.count("\n") == 1
