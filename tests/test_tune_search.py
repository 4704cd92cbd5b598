"""A small tune on a real Dask cluster improves a deliberately bad start, and a stopped tune
resumes where it stopped, to the same result.

Small: the heading hold (the cheapest flight, 60 s of vehicle time), one search draw, two
generations of four candidates, one check draw: 21 flights, a batch per draw.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rov_hil.model.vehicle import default_vehicle_path
from rov_hil.tune.paramfile import read_params, write_params
from rov_hil.tune.workflow import journal_path, run_tune

HIL = Path(sys.executable).with_name("hil")
# About 20 flights of a second each: well inside the default timeout on an idle machine, not
# on one shared by several test runs.
pytestmark = pytest.mark.timeout(1200)
# Corrections at most every 4 s and only beyond 7 deg: the heading wanders (about 5 deg RMS).
BAD_START = {"STEER_GAP_S": 4.0, "STEER_BAND_RAD": 0.12}
SMALL = dict(task="heading_hold", draws=1, check_draws=1, generations=2, population=4, current_max_m_s=0.1)
SMALL_ARGS = ["--task", "heading_hold", "--draws", "1", "--check-draws", "1", "--generations", "2",
              "--population", "4", "--current-max", "0.1", "--workers", "1"]


@pytest.fixture(scope="module")
def bad_start(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("start") / "bad.params"
    write_params(path, BAD_START, ["a deliberately bad heading hold"])
    return path


@pytest.fixture(scope="module")
def tuned(tmp_path_factory, bad_start):
    out = tmp_path_factory.mktemp("tuned") / "tuned.params"
    result, values = run_tune(vehicle_file=default_vehicle_path(), start=bad_start, out=out, workers=1, **SMALL)
    return out, result, values


def test_a_small_tune_improves_a_bad_start(tuned):
    out, result, values = tuned
    (task,) = result.tasks
    assert task.after.tracking_mean < 0.8 * task.before.tracking_mean, (task.before, task.after)
    assert task.after.feasible
    assert read_params(out) == pytest.approx(values)
    assert set(values) == {d.name for d in task.dimensions}  # what it searched (the start's names among them)
    # asked: the start and 2 x 4 candidates, each parameter up and down and the chosen point
    # again, before and after on the check draw (the chosen point's flight comes from the journal)
    asked = (1 + 2 * 4) + (2 * len(task.dimensions) + 1) + 2
    assert result.flights_flown + result.flights_reused <= asked and result.flights_reused >= 1


def test_the_report_says_before_after_old_new_and_sensitivity(tuned):
    out, result, values = tuned
    stem = out.with_suffix("")
    js = json.loads(Path(f"{stem}.report.json").read_text())
    (task,) = js["tasks"]
    old = {p["name"]: p["old"] for p in task["parameters"]}
    new = {p["name"]: p["new"] for p in task["parameters"]}
    assert old["STEER_GAP_S"] == 4.0 and old["STEER_BAND_RAD"] == pytest.approx(0.12)
    assert new == pytest.approx(values)
    assert all(p["sensitivity"] is not None and {"tracking_up", "tracking_down", "ops_up", "ops_down"}
               <= set(p["sensitivity"]) for p in task["parameters"])
    assert task["after"]["tracking_mean"] < task["before"]["tracking_mean"]
    assert len(task["candidates"]) == 1 + 2 * 4 and task["candidates"][0]["generation"] == 0
    assert Path(f"{stem}.tradeoff.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = Path(f"{stem}.report.md").read_text()
    assert "| heading_hold | STEER_GAP_S | 4 |" in md and "tradeoff.png" in md


def test_a_stopped_tune_resumes_to_the_same_result(tuned, bad_start, tmp_path):
    """The journal cut where a stop would leave it: the resumed tune flies only what is
    missing and chooses the same parameters."""
    out, first, values = tuned
    again = tmp_path / "again.params"
    lines = journal_path(out).read_text().splitlines(keepends=True)
    kept = 15
    journal_path(again).write_text("".join(lines[:1 + kept]) + lines[1 + kept][:20])  # a line cut mid-write
    result, values_again = run_tune(vehicle_file=default_vehicle_path(), start=bad_start, out=again, workers=1,
                                    resume=True, **SMALL)
    assert values_again == values
    assert result.flights_flown == first.flights_flown - kept
    assert result.tasks[0].after == first.tasks[0].after


def test_resume_refuses_a_journal_of_other_settings(tuned, bad_start, tmp_path):
    from rov_hil.errors import UserError

    out, _, _ = tuned
    other = tmp_path / "other.params"
    shutil.copy(journal_path(out), journal_path(other))
    with pytest.raises(UserError, match=r"other settings \(generations\)"):
        run_tune(vehicle_file=default_vehicle_path(), start=bad_start, out=other, workers=1, resume=True,
                 **{**SMALL, "generations": 3})


def test_the_command_stops_on_a_signal_and_resumes(bad_start, tmp_path):
    out = tmp_path / "cli.params"
    argv = [str(HIL), "tune", str(default_vehicle_path()), "--out", str(out), "--start", str(bad_start), *SMALL_ARGS]
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if journal_path(out).exists() and len(journal_path(out).read_text().splitlines()) >= 4:
            break
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "--resume goes on from there" in stdout
    assert not out.exists()
    kept = len(journal_path(out).read_text().splitlines()) - 1
    assert kept >= 3
    done = subprocess.run(argv + ["--resume"], capture_output=True, text=True, env=env, timeout=600)
    assert done.returncode == 0, done.stderr
    assert f"resuming from {journal_path(out)} ({kept} flights kept)" in done.stdout
    assert "heading_hold: heading RMSE" in done.stdout
    assert read_params(out)


def test_a_choice_the_fresh_draws_do_not_confirm_leaves_the_parameters_as_they_were(tmp_path):
    # The reference vehicle's depth hold, its defaults already good: searched on one draw, the
    # search's choice (seed 1: 0.0201 -> 0.0265 m on the two check draws) is not confirmed.
    out = tmp_path / "depth.params"
    argv = [str(HIL), "tune", str(default_vehicle_path()), "--out", str(out), "--task", "depth_hold", "--draws", "1",
            "--check-draws", "2", "--generations", "1", "--population", "4", "--workers", "1", "--seed", "1"]
    done = subprocess.run(argv, capture_output=True, text=True, env={**os.environ, "RERUN_ANALYTICS": "0"},
                          timeout=600)
    assert done.returncode == 0, done.stderr
    assert "hil tune: depth_hold: the fresh draws did not confirm the search's choice (depth RMSE" in done.stdout
    js = json.loads(out.with_suffix(".report.json").read_text())
    (task,) = js["tasks"]
    assert task["kept_start"] and task["tuned"]["tracking_mean"] > task["before"]["tracking_mean"]
    assert all(p["new"] == p["old"] for p in task["parameters"])  # what is written is what it flew before
    assert read_params(out) == pytest.approx({p["name"]: p["old"] for p in task["parameters"]})
    assert "**the check draws did not confirm the search's choice**" in out.with_suffix(".report.md").read_text()
