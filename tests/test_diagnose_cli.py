"""`hil diagnose` as a user runs it: the files it writes, damaged and thin logs, errors."""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from rov_hil.diagnose.harness import draw_effect, fly_hidden
from rov_hil.model import default_vehicle_path, load_vehicle
from rov_hil.model.programmes import programme
from rov_hil.sim.simflight import fly_programme

ENV = {**os.environ, "RERUN_ANALYTICS": "0"}


def hil(*args, check=True):
    proc = subprocess.run([sys.executable, "-m", "rov_hil.cli.main", *map(str, args)], capture_output=True, text=True,
                          timeout=600, env=ENV)
    if check and proc.returncode != 0:
        raise AssertionError(proc.stderr)
    return proc


def rerun_cli() -> str:
    return str(Path(sys.executable).with_name("rerun"))


@dataclass
class Truth:
    parameters: dict


@pytest.fixture(scope="module")
def current_run(tmp_path_factory):
    """The round trip a user makes: a vehicle file WITH an effect flies a flight (`hil sim`),
    and `hil diagnose` gets only the log and the nominal vehicle."""
    tmp = tmp_path_factory.mktemp("cli")
    truth = Truth(draw_effect("current", random.Random(202)))
    text = default_vehicle_path().read_text() + "\n[effects.current]\n" + "".join(
        f"{k} = {v!r}\n" for k, v in truth.parameters.items())
    (tmp / "with_current.toml").write_text(text)
    hil("sim", "--vehicle", tmp / "with_current.toml", "--programme", "mixed", "--seed", "202", "--duration", "75",
        "--out", tmp / "flight.tlog")
    out = tmp / "diag"
    proc = hil("diagnose", tmp / "flight.tlog", "--out", out)
    return truth, out, proc, json.loads((out / "report.json").read_text())


def test_diagnose_names_the_effect_on_one_line_and_writes_every_output(current_run):
    truth, out, proc, js = current_run
    assert "current" in proc.stdout and "held-out gap" in proc.stdout
    assert len(proc.stdout.strip().splitlines()) == 1
    for name in ("report.json", "report.md", "vehicle.toml", "diagnosis.rrd", "tracks.png", "residuals.png",
                 "gap_map.png", "gap_by_channel.png", "candidates.png"):
        assert (out / name).stat().st_size > 0, name


def test_report_json_holds_effect_parameters_gaps_candidates_and_localisation(current_run):
    truth, out, proc, js = current_run
    assert js["effect"] == "current"
    for name, value in truth.parameters.items():
        p = js["parameters"][name]
        assert abs(p["value"] - value) <= 0.02
        assert p["ci95"][0] <= p["value"] <= p["ci95"][1]
    for gap in (js["gap_before"], js["gap_after"]):
        assert {"depth_m", "yaw_rad", "r_rad_s", "north_m", "u_m_s", "total"} <= set(gap)
    assert js["gap_after"]["total"] <= 0.5 * js["gap_before"]["total"]
    assert {c["effect"] for c in js["candidates"]} == {
        "current", "buoyancy_offset", "cb_offset", "reverse_thrust_ratio", "thruster_lag", "thruster_gain",
        "damping_scale", "added_mass_scale", "gyro_bias", "tether_drag"}
    assert all("heldout_total" in c and "delta_bic" in c for c in js["candidates"])
    dis = js["disagreement"]
    assert set(dis["dof_by_regime"]) == {"surge", "sway", "heave", "roll", "pitch", "yaw"}
    assert set(dis["dof_by_regime"]["surge"]) == {"thrusters off", "forward", "reverse", "turning", "diving",
                                                 "surfacing", "shallow", "mid", "deep"}  # depth: thirds of its range
    assert dis["windows"] and {"t0_s", "t1_s", "total", "channel"} <= set(dis["windows"][0])
    # A current moves the vehicle over ground: the horizontal DOFs carry the gap.
    worst = max(dis["dofs"], key=lambda k: dis["dofs"][k] or 0)
    assert worst in ("surge", "sway")


def test_report_md_tells_the_story_with_its_plots(current_run):
    _, out, _, js = current_run
    md = (out / "report.md").read_text()
    assert "Verdict: `named`** (effect `current`" in md
    assert md.splitlines()[0].startswith("# `flight.tlog`: named: `current`")
    for png in ("tracks.png", "residuals.png", "gap_map.png"):
        assert f"]({png})" in md
        data = (out / png).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000  # a real plot, not an empty canvas


def test_the_rrd_reads_back_with_the_three_tracks(current_run):
    _, out, _, _ = current_run
    rrd = out / "diagnosis.rrd"
    verify = subprocess.run([rerun_cli(), "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=120,
                            env=ENV)
    assert verify.returncode == 0, verify.stderr
    dump = subprocess.run([rerun_cli(), "rrd", "print", str(rrd)], capture_output=True, text=True, timeout=120,
                          env=ENV)
    assert dump.returncode == 0, dump.stderr
    for track in ("measured", "nominal", "augmented"):
        assert f"/channels/depth_m/{track}" in dump.stdout or f"channels/depth_m/{track}" in dump.stdout


def test_vehicle_toml_carries_the_effect_and_drives_hil_sim(current_run, tmp_path):
    truth, out, _, js = current_run
    vehicle = load_vehicle(out / "vehicle.toml")
    for name, p in js["parameters"].items():
        assert vehicle.effects.get("current", name) == pytest.approx(p["value"], abs=1e-6)
    assert "# added by `hil diagnose`" in (out / "vehicle.toml").read_text()
    assert "provenance" in (out / "vehicle.toml").read_text()  # the original comments survive
    proc = hil("sim", "--vehicle", out / "vehicle.toml", "--programme", "straight", "--duration", "5",
               "--out", tmp_path / "again.tlog")
    assert (tmp_path / "again.tlog").stat().st_size > 0, proc.stderr


def test_damaged_log_without_positioning_reports_both_and_is_still_diagnosed(tmp_path):
    truth = fly_hidden("buoyancy_offset", 203, tmp_path / "f.tlog", duration_s=60.0, has_position=False)
    data = bytearray(truth.path.read_bytes())
    n = len(data)
    for k in range(12):  # garbage in the middle of the log
        i = n // 4 + k * (n // 30)
        data[i:i + 6] = b"\xfe\x00\xff\x13\x37\x00"
    (tmp_path / "damaged.tlog").write_bytes(bytes(data[: n - 23]))  # and cut mid-record
    out = tmp_path / "diag"
    proc = hil("diagnose", tmp_path / "damaged.tlog", "--out", out, "--no-rrd")
    assert "damaged" in proc.stderr and "LOCAL_POSITION_NED" in proc.stderr
    js = json.loads((out / "report.json").read_text())
    assert any("damaged" in n for n in js["notes"])
    assert {"north_m", "east_m", "u_m_s", "v_m_s", "w_m_s"} <= set(js["channels_unavailable"])
    assert "tether_drag" in js["unidentifiable"]
    assert js["effect"] == "buoyancy_offset"
    assert js["parameters"]["net_buoyancy_N"]["value"] == pytest.approx(truth.parameters["net_buoyancy_N"], rel=0.1)
    assert "not compared" in (out / "report.md").read_text()


def test_reverse_asymmetry_is_reported_unrevealable_when_nothing_ran_in_reverse(tmp_path):
    path = tmp_path / "straight.tlog"
    fly_programme(load_vehicle(), programme("turn"), 36.0, path, seed=5)  # port thruster forward only
    out = tmp_path / "diag"
    hil("diagnose", path, "--out", out, "--no-rrd")
    js = json.loads((out / "report.json").read_text())
    assert js["effect"] == "none"
    assert "reverse" in js["unidentifiable"]["reverse_thrust_ratio"]
    assert "reverse_thrust_ratio" not in {c["effect"] for c in js["candidates"]}
    assert "cannot reveal" in (out / "report.md").read_text()


def test_a_missing_flight_is_a_one_line_error(tmp_path):
    proc = hil("diagnose", tmp_path / "nope.tlog", check=False)
    assert proc.returncode == 2
    assert proc.stderr.strip().startswith("hil diagnose:") and len(proc.stderr.strip().splitlines()) == 1


def test_a_log_too_short_to_diagnose_is_a_one_line_error(tmp_path):
    path = tmp_path / "short.tlog"
    fly_programme(load_vehicle(), programme("straight"), 4.0, path, seed=1)
    proc = hil("diagnose", path, "--out", tmp_path / "d", check=False)
    assert proc.returncode == 2
    assert "too little usable flight" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
