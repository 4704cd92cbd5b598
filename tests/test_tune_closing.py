"""Closing the loop: `hil sim --params` and `hil run --params` fly with a tuned file."""

from __future__ import annotations

import contextlib
import io
import subprocess
import sys
from pathlib import Path

import pytest

from rov_hil.cli.main import main
from rov_hil.sim.manoeuvres import fly_manoeuvre
from rov_hil.tune.paramfile import write_params
from rov_hil.tune.space import flight_settings

HIL = Path(sys.executable).with_name("hil")
# The lag vehicle's fix (docs/TUNE.md): spin on the spot only beyond 0.5 rad, not 0.25.
TUNED = {"STEER_TURN_RAD": 0.5, "STEER_LEAD_S": 0.3, "RELAY_CYCLE_S": 1.5}


def _hil(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def test_hil_sim_flies_a_manoeuvre_with_the_files_parameters(tmp_path, vehicle):
    path = tmp_path / "tuned.params"
    write_params(path, TUNED)
    code, out, err = _hil(["sim", "--manoeuvre", "heading_hold", "--params", str(path), "--current", "0", "0.1",
                           "--seed", "3"])
    assert code == 0, err
    params, cycle = flight_settings(TUNED, vehicle)
    same = fly_manoeuvre("heading_hold", vehicle, seed=3, current_east_m_s=0.1, autopilot_params=params,
                         relay_cycle_s=cycle)
    default = fly_manoeuvre("heading_hold", vehicle, seed=3, current_east_m_s=0.1)
    assert f"heading RMSE: {same.metric('heading RMSE'):.3g} deg" in out
    assert same.metric("heading RMSE") != default.metric("heading RMSE")


@pytest.mark.parametrize("argv,says", [
    (["--programme", "turn", "--duration", "2", "--out", "x.tlog"], "--params applies to --manoeuvre only"),
    (["--manoeuvre", "survey"], "FS_GCS_ENABLE is not an autopilot parameter a simulated flight applies"),
])
def test_hil_sim_refuses_params_it_cannot_fly(tmp_path, monkeypatch, argv, says):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "p.params"
    write_params(path, {"FS_GCS_ENABLE": 0.0} if "survey" in argv else TUNED)
    code, _, err = _hil(["sim", *argv, "--params", str(path)])
    assert code == 2 and says in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x.tlog").exists()


def test_hil_run_sets_the_file_on_the_emulated_firmware_and_flies_a_script(tmp_path):
    path = tmp_path / "tuned.params"
    write_params(path, {**TUNED, "LOS_LOOKAHEAD_M": 2.0})
    proc = subprocess.run([str(HIL), "run", "--sim", "--speed", "5", "--params", str(path), "--script",
                           "heading_hold", "--headless", "--no-rrd", "--connect-timeout", "30",
                           "--tlog", str(tmp_path / "f.tlog")],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "hil run: --params: all 4 parameters held by the vehicle" in proc.stdout
    assert "heading RMSE:" in proc.stdout
