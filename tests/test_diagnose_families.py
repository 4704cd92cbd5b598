"""Flights as they really are, diagnosed blind (rov_hil.diagnose.families): physics outside the
library that the catalogue now holds, physics that changes mid-flight, a sensor effect, and
messy logs. Each is judged as the bench judges it."""

from __future__ import annotations

import pytest

from rov_hil.diagnose.families import fly_family, judge
from rov_hil.diagnose.workflow import diagnose
from rov_hil.model import load_vehicle
from rov_hil.model.effects import EXTRA_FORCE


@pytest.fixture(scope="module")
def diagnosed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("families")
    cache = {}

    def get(family: str, seed: int):
        if (family, seed) not in cache:
            ff = fly_family(family, seed, tmp / f"{family}_{seed}.tlog")
            cache[family, seed] = (ff, diagnose(ff.path, load_vehicle(), progress=False))
        return cache[family, seed]

    return get


def test_thrust_that_falls_with_speed_is_found_as_each_thruster_on_times_its_speed(diagnosed):
    ff, d = diagnosed("speed_thrust", 7)
    right, outcome = judge(ff, d)
    assert right, outcome
    terms = next(f for f in [d.chosen, *(x.fit for x in d.further)] if f.effect == EXTRA_FORCE)
    # Each propeller loses |T| V_a / V0 of its 3.73 N: -3.73 / V0 N per m/s along it.
    surge = {p: v for p, v in zip(terms.params, terms.theta) if p.startswith("surge.on_") and p.endswith("_x_speed")}
    assert surge and all(v == pytest.approx(-3.73 / ff.parameters["v0_m_s"], rel=0.15) for v in surge.values())


def test_a_swell_is_found_at_its_period_and_worded_as_a_wave_that_decays_with_depth(diagnosed):
    ff, d = diagnosed("swell", 3)
    right, outcome = judge(ff, d)
    assert right, outcome
    table = dict(d.augmented.effects.values["extra_force"])
    assert table["swell.period_s"] == pytest.approx(ff.parameters["period_s"], rel=0.02)
    from rov_hil.model.force_terms import words

    line = next(w for w in words(table) if w.startswith("heave"))
    assert "sin(2 pi t /" in line and "exp(-depth /" in line


def test_a_compass_that_reads_off_while_a_thruster_runs_is_not_taken_for_a_force(diagnosed):
    ff, d = diagnosed("thruster_compass", 2)
    right, outcome = judge(ff, d)
    assert right, outcome
    assert d.verdict == "unexplained" and d.headline.startswith("yaw")


def test_a_thruster_that_loses_gain_mid_flight_is_named_with_when_and_from_what_to_what(diagnosed, tmp_path):
    ff, d = diagnosed("change", 1)
    right, outcome = judge(ff, d)
    assert right, outcome
    assert d.change is not None and " -> " in d.change.words()
    # no segment is replayed across the change: it would hold both physics
    assert not any(t0 - 1.0 <= d.change.at_s <= t0 + d.plan.length_s + 1.0 for t0 in d.plan.t0_s)
    assert any("left out of the replay" in n for n in d.data.notes)
    from rov_hil.diagnose.report import write_report

    js = write_report(d, tmp_path / "out", rrd=False)
    assert js["change"]["effect"] == ff.effect
    assert "changed during the flight" in (tmp_path / "out" / "vehicle.toml").read_text()


def test_a_thruster_that_gains_a_lag_mid_flight_is_named_with_its_time_constant_and_when(diagnosed):
    # Weed on a propeller slows its response: the nominal model's residual follows the relay
    # levels' lagged differences, differently after the change (bench seed of the change family).
    ff, d = diagnosed("change", 20374214)
    assert ff.effect == "thruster_lag"
    right, outcome = judge(ff, d)
    assert right, outcome
    assert d.change.changed == ("time_constant_s",)


@pytest.mark.parametrize("family, seed", [("lossy", 4), ("lossy", 20375216), ("gapped", 5), ("reboot", 6),
                                          ("crowded", 7), ("coarse", 8)])
def test_a_messy_log_is_diagnosed_around_what_it_lost(diagnosed, family, seed):
    ff, d = diagnosed(family, seed)
    right, outcome = judge(ff, d)
    assert right, outcome
    assert d.data.log is not None
