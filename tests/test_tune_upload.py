"""Uploading a tune to both firmwares: set with PARAM_SET, every one read back, and each
refusal said with its reason; a name the vehicle lacks and a value outside the table's
bounds are refused before anything is sent."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from rov_hil.model import load_vehicle
from rov_hil.telemetry import ParamSet
from rov_hil.tune.paramfile import write_params
from rov_hil.tune.space import table
from rov_hil.tune.upload import upload

HIL = Path(sys.executable).with_name("hil")
WANTED = {
    "HDG_KP": 5.5,  # set and read back
    "STEER_GAP_S": 0.791,  # set (a value float32 cannot hold exactly: read back as the wire carries it)
    "DEPTH_KD": 3.0,  # the vehicle already holds it
    "STEER_LEAD_S": 99.0,  # outside the table's bounds (0..5): never sent
    "RELAY_OFF_THR": 0.9,  # inside its bounds, but above RELAY_ON_THR: the vehicle refuses it and says why
    "NO_SUCH_PARAM": 1.0,  # neither vehicle has it
}


def test_an_upload_sets_reads_back_and_says_why_not(target):
    vehicle = load_vehicle()
    sent: list[str] = []
    with target.link(speed=5.0) as (_, link):
        original = link.send

        def send(record, *a, **kw):
            if isinstance(record, ParamSet):
                sent.append(record.param_id)
            return original(record, *a, **kw)

        link.send = send
        wanted = dict(WANTED)
        if target.is_board:
            wanted["LOS_LOOKAHEAD_M"] = 2.0  # the board has no positioning, so no LOS guidance
        lines = {x.name: x for x in upload(link, wanted, table(vehicle))}
        held = {n: float(link.param_get(n).value) for n in ("HDG_KP", "STEER_GAP_S", "STEER_LEAD_S", "RELAY_OFF_THR")}
    assert lines["HDG_KP"].status == "set" and lines["HDG_KP"].held == 5.5 == held["HDG_KP"]
    assert lines["STEER_GAP_S"].status == "set" and held["STEER_GAP_S"] == pytest.approx(0.791, abs=1e-7)
    assert lines["DEPTH_KD"].status == "unchanged"
    assert lines["STEER_LEAD_S"].status == "not sent" and "range 0..5" in lines["STEER_LEAD_S"].reason
    assert held["STEER_LEAD_S"] == pytest.approx(0.2)  # untouched
    assert lines["RELAY_OFF_THR"].status == "refused" and "RELAY_OFF_THR" in lines["RELAY_OFF_THR"].reason
    assert held["RELAY_OFF_THR"] == pytest.approx(0.25)
    assert lines["NO_SUCH_PARAM"].status == "not sent" and lines["NO_SUCH_PARAM"].absent
    assert "no such parameter" in lines["NO_SUCH_PARAM"].reason
    if target.is_board:
        assert lines["LOS_LOOKAHEAD_M"].absent
    # Refused before anything was sent: never on the wire. The rest: once each (no retries needed).
    assert "STEER_LEAD_S" not in sent and "NO_SUCH_PARAM" not in sent and "LOS_LOOKAHEAD_M" not in sent
    assert sorted(sent) == ["HDG_KP", "RELAY_OFF_THR", "STEER_GAP_S"]
    assert all("\n" not in x.line() for x in lines.values())


@pytest.mark.timeout(1200)  # a tiny tune first: 14 flights, a minute alone, longer on a shared machine
def test_hil_tune_upload_sets_a_tuned_file_on_the_emulated_firmware(tmp_path):
    """The command end to end: a tiny tune, then --upload --port to firmware_sim on its pty."""
    from rov_hil.link.pty_pair import SimVehicle

    out = tmp_path / "t.params"
    with SimVehicle(speed=5.0) as sim:
        proc = subprocess.run(
            [str(HIL), "tune", str(Path(__file__).resolve().parents[1] / "rov_hil/vehicles/amc_rov_iv.toml"),
             "--task", "depth_hold", "--out", str(out), "--draws", "1", "--check-draws", "1", "--generations", "1",
             "--population", "2", "--workers", "1", "--upload", "--port", sim.path],
            capture_output=True, text=True, timeout=900, env={**os.environ, "RERUN_ANALYTICS": "0"})
    assert proc.returncode == 0, proc.stderr
    uploaded = [line for line in proc.stdout.splitlines() if line.startswith("upload: ")]
    assert uploaded[-1] == "upload: all 4 parameters held by the vehicle"
    assert {line.split()[1] for line in uploaded[:-1]} == {"DEPTH_KP", "DEPTH_KI", "DEPTH_KD", "DEPTH_DEADZONE"}


def test_upload_needs_a_port_and_a_port_needs_upload(tmp_path):
    from rov_hil.cli.main import main

    v = Path(__file__).resolve().parents[1] / "rov_hil/vehicles/amc_rov_iv.toml"
    for extra, says in ((["--upload"], "--upload needs the vehicle's serial device"),
                        (["--port", "/dev/null"], "--port says where to --upload")):
        import contextlib
        import io

        err = io.StringIO()
        with contextlib.redirect_stderr(err):
            code = main(["tune", str(v), "--task", "survey", "--out", str(tmp_path / "x.params"), *extra])
        assert code == 2 and says in err.getvalue() and len(err.getvalue().strip().splitlines()) == 1
        assert not (tmp_path / "x.params").exists()


def test_hil_run_refuses_a_params_file_the_vehicle_would_refuse_before_connecting(tmp_path):
    bad = tmp_path / "bad.params"
    write_params(bad, {"HDG_KP": 5.5, "STEER_LEAD_S": 99.0})
    proc = subprocess.run([str(HIL), "run", "--sim", "--headless", "--duration", "1", "--params", str(bad),
                           "--tlog", str(tmp_path / "x.tlog")], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"hil run: {bad}: STEER_LEAD_S=99 refused: range 0..5"
    assert not (tmp_path / "x.tlog").exists()
