"""Named manoeuvres flown over a live link to the emulated firmware (metrics from telemetry)."""

from __future__ import annotations

import pytest

from rov_hil.errors import UserError
from rov_hil.link.pty_pair import sim_link
from rov_hil.sim.scripts import run_script

SPEED = 20.0


@pytest.fixture
def link():
    # At 20x the GCS failsafe's 5 vehicle seconds are a quarter of a wall second: a CI machine
    # that stalls this process that long would disarm the vehicle. The failsafe is not what
    # these tests are about (test_a_failsafe_that_disarms_the_vehicle_stops_the_script is).
    with sim_link(speed=SPEED, extra_args=("--param", "FS_GCS_TIMEOUT=60")) as (sim, link):
        yield link


def test_straight_script_reports_the_steady_speed_over_the_link(link):
    lines = []
    metrics = {m.name: m.value for m in run_script(link, "straight", speed=SPEED, print_fn=lines.append)}
    assert metrics["steady speed"] == pytest.approx(0.78, abs=0.05)
    assert lines[0].startswith("straight:") and any(line.startswith("steady speed: ") for line in lines)


def test_survey_script_flies_the_readme_survey_with_the_manoeuvre_metrics(link):
    from rov_hil.model import load_vehicle
    from rov_hil.sim.manoeuvres import fly_manoeuvre

    frames = []
    metrics = run_script(link, "survey", speed=SPEED, print_fn=lambda s: None, on_frames=frames.extend)
    by_name = {m.name: m.value for m in metrics}
    assert by_name["cross-track RMSE"] <= 0.15
    assert by_name["survey time"] < 240  # it finished the 4 x 10 m lanes
    reference = fly_manoeuvre("survey", load_vehicle(), seed=5)
    assert [m.name for m in metrics] == [m.name for m in reference.metrics]  # one metric set
    assert frames  # the recorder saw the flight


def test_depth_hold_script_holds_within_5_cm():
    # 5x, not 20x: the script lets go of the stick on its own clock, and at 20x a busy machine's
    # latency is a vehicle second of descent past the mark (the hold is right, the test is not).
    with sim_link(speed=5.0, extra_args=("--state", "none")) as (sim, link):
        metrics = {m.name: m.value for m in run_script(link, "depth_hold", speed=5.0, print_fn=lambda s: None)}
    assert metrics["steady depth error"] <= 0.05
    assert metrics["relay switches"] <= 60


def test_a_failsafe_that_disarms_the_vehicle_stops_the_script_and_says_why():
    # No GCS heartbeat from this end: the vehicle's GCS failsafe disarms it a second after arming.
    quiet = sim_link(speed=5.0, heartbeat=False, extra_args=("--param", "FS_GCS_TIMEOUT=1"))
    said = r"script: the vehicle disarmed at [\d.]+ s: GCS failsafe"
    with quiet as (sim, link), pytest.raises(UserError, match=said):
        run_script(link, "heading_hold", speed=5.0, print_fn=lambda s: None)


def test_unknown_script_is_one_line(link):
    with pytest.raises(UserError, match="unknown script 'loop'; choose one of"):
        run_script(link, "loop")


def test_hil_run_script_flies_headless_and_prints_metrics(tmp_path):
    import subprocess
    import sys

    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "rov_hil.cli.main",
            "run",
            "--sim",
            "--speed",
            "20",
            "--script",
            "turn",
            "--tlog",
            str(tmp_path / "turn.tlog"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "steady yaw rate: " in proc.stdout
    bad = subprocess.run(
        [sys.executable, "-m", "rov_hil.cli.main", "run", "--sim", "--script", "loop"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "unknown script 'loop'" in bad.stderr


@pytest.fixture
def cross_current_link(tmp_path):
    """The emulated firmware flying a vehicle in the benchmark's 0.1 m/s current from the west."""
    from rov_hil.model import default_vehicle_path

    vehicle = tmp_path / "in_current.toml"
    vehicle.write_text(default_vehicle_path().read_text() + "\n[effects.current]\nnorth_m_s = 0.0\neast_m_s = 0.1\n")
    # 5x: at 20x a busy machine lets the vehicle clock outrun the link, and the figures with it
    with sim_link(speed=5.0, vehicle=vehicle, extra_args=("--state", str(tmp_path / "ops.json"))) as (sim, link):
        yield link


@pytest.mark.parametrize(
    "name,error,bound,ops",
    [
        ("survey", "cross-track RMSE", 0.15, 300),
        ("heading_hold", "heading RMSE", 3.0, 180),
        ("depth_hold", "depth RMSE", 0.05, 60),
    ],
)
def test_the_bars_hold_over_the_live_link_in_a_cross_current(cross_current_link, name, error, bound, ops):
    metrics = {m.name: m.value for m in run_script(cross_current_link, name, speed=5.0, print_fn=lambda s: None)}
    # The bars themselves, as `hil sim --manoeuvre` holds them (tests/test_control_manoeuvres.py):
    # the script's stretches run on the vehicle's clock and the onboard laws on its sensor
    # samples, so the machine's load does not change the flight (bench/RESULTS.md, relay wear).
    assert metrics[error] <= bound
    assert metrics["relay switches"] <= ops  # operations of the six physical relays, from SERVO_OUTPUT_RAW
    assert metrics["relay switches"] >= metrics["thruster level changes"]


def test_a_script_stretch_lasts_its_vehicle_seconds_even_when_the_firmware_runs_slower_than_asked(link):
    # Asked for 4x the speed the firmware runs at (a machine too busy for the asked speed):
    # timed on the wall clock the stretch would be a quarter of its length.
    from rov_hil.sim.scripts import _fly, _Recorder

    rec = _Recorder()
    _fly(link, rec, 3.0, SPEED * 4)
    stamps = [t for t, _ in rec.yaw]
    assert 3.0 - 0.05 <= stamps[-1] - stamps[0] <= 3.0 + 0.5
