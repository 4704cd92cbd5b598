"""Flights whose effect is outside the library: the verdict is `unexplained` with where the gap
is and what it follows, and the term search finds the missing force when the catalogue has
it (written as [effects.extra_force], flown by `hil sim`, the gap shrinks), or nothing when it
does not (a sensor effect): never a confident wrong library name."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from rov_hil.diagnose.outside import fly_outside
from rov_hil.diagnose.report import write_report
from rov_hil.diagnose.workflow import diagnose
from rov_hil.model import load_vehicle
from rov_hil.model.effects import EXTRA_FORCE

DURATION_S = 60.0
ENV = {**os.environ, "RERUN_ANALYTICS": "0"}


@pytest.fixture(scope="module")
def diagnosed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("unexplained")
    cache = {}

    def get(effect: str, seed: int):
        if effect not in cache:
            truth = fly_outside(effect, seed, tmp / f"{effect}.tlog", duration_s=DURATION_S)
            d = diagnose(truth.path, load_vehicle(), progress=False)
            cache[effect] = (truth, d, tmp)
        return cache[effect]

    return get


def test_a_pitch_moment_from_the_vertical_thrusters_wash_is_unexplained_and_its_term_is_found(diagnosed):
    truth, d, tmp = diagnosed("vertical_wash", 21)
    assert d.verdict == "unexplained", (d.decision.reason, d.set_log)
    assert d.headline.startswith("pitch:") and "follows the vertical thruster" in d.headline, d.headline
    assert d.effects == [EXTRA_FORCE]
    found = dict(zip(d.chosen.params, map(float, d.chosen.theta)))
    assert set(found) == {"pitch.relay_vertical"}
    assert found["pitch.relay_vertical"] == pytest.approx(truth.parameters["pitch_N_m"], rel=0.10)
    assert d.gap_after.total <= 0.5 * d.gap_before.total  # the found term shrinks the gap

    js = write_report(d, tmp / "out", rrd=False)
    assert js["verdict"] == "unexplained" and js["effect"] == EXTRA_FORCE
    assert js["found_terms"]["kept"] and "pitch moment" in js["found_terms"]["words"][0]
    first = (tmp / "out" / "report.md").read_text().splitlines()[0]
    assert "unexplained" in first and d.headline in first
    assert (tmp / "out" / "follows.png").stat().st_size > 0
    written = load_vehicle(tmp / "out" / "vehicle.toml")
    assert written.effects.get(EXTRA_FORCE, "pitch.relay_vertical") == pytest.approx(found["pitch.relay_vertical"],
                                                                                      rel=1e-4)


def test_the_found_term_flies_in_hil_sim_and_its_replay_follows_the_flight(diagnosed):
    from rov_hil.link.flightlog import read_flight

    truth, d, tmp = diagnosed("vertical_wash", 21)
    if not (tmp / "out" / "vehicle.toml").exists():
        write_report(d, tmp / "out", rrd=False)
    for name, vehicle in (("nominal", None), ("found", tmp / "out" / "vehicle.toml")):
        args = [
            sys.executable,
            "-m",
            "rov_hil.cli.main",
            "sim",
            "--inputs",
            str(truth.path),
            "--out",
            str(tmp / f"{name}.tlog"),
        ]
        if vehicle is not None:
            args += ["--vehicle", str(vehicle)]
        subprocess.run(args, check=True, capture_output=True, env=ENV, timeout=300)
    measured = read_flight(truth.path).attitude
    import numpy as np

    def pitch_rms(path):
        rep = read_flight(path).attitude
        m = np.interp(rep.t_s, measured.t_s, measured.values[:, 1])
        return float(np.sqrt(np.mean((rep.values[:, 1] - m) ** 2)))

    # One open-loop replay of the whole minute: the found moment keeps it on the flight's pitch.
    assert pitch_rms(tmp / "found.tlog") < 0.3 * pitch_rms(tmp / "nominal.tlog")


def test_a_compass_deviation_is_unexplained_localised_in_yaw_and_no_term_is_added(diagnosed):
    truth, d, tmp = diagnosed("compass_deviation", 22)
    assert d.verdict == "unexplained", (d.decision.reason, d.set_log)
    assert d.headline.startswith("yaw:"), d.headline
    assert not [e for e in d.effects if e != EXTRA_FORCE]  # never a library name
    assert EXTRA_FORCE not in d.effects  # a sensor effect: no force closes it
    assert d.augmented.effects.active() == ()


def test_terms_the_replay_prefers_win_over_the_windows_first_choice(tmp_path):
    """A buoyant vehicle with a compressible float (the blind bench's seed 20331214, 1.9 l
    of air): on the windows, heave drag w|w| and the vertical relay fit its heave force best,
    but they leave the replay 14x the noise off; the best terms without them (depth) replay
    better, and the found force is the float's: it follows depth."""
    truth = fly_outside("compressible_float", 20331214, tmp_path / "float.tlog", duration_s=120.0)
    d = diagnose(truth.path, load_vehicle(), progress=False)
    assert d.verdict == "unexplained"
    assert d.terms is not None and d.terms.alternative.startswith("heave: ")
    kept = d.chosen if d.chosen is not None and d.chosen.effect == EXTRA_FORCE else None
    assert kept is not None and "heave.depth_m" in kept.params, d.set_log
    assert "heave.w_abs_w" not in kept.params
    depth = float(kept.theta[kept.params.index("heave.depth_m")])
    assert depth > 0.0  # deeper, less air: the vehicle grows heavier (NED +z is down)
    assert d.gap_after.total < 0.2 * d.gap_before.total
