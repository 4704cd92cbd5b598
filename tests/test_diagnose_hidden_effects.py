"""The model-gap workflow on flights in which an effect is hidden.

Each flight is flown by the emulated vehicle carrying one effect drawn by the harness (random
magnitude, seeds the diagnosis never sees) with sensor noise; the diagnosis gets only the
.tlog and the nominal vehicle. A small set here; bench/bench_diagnose.py runs >= 10 per effect.
"""

from __future__ import annotations

import pytest

from rov_hil.diagnose.gap import channels_made_worse
from rov_hil.diagnose.harness import fly_hidden
from rov_hil.diagnose.workflow import diagnose
from rov_hil.model import load_vehicle

DURATION_S = 75.0
SEEDS = {"none": 101, "current": 102, "buoyancy_offset": 103, "gyro_bias": 104, "thruster_gain": 105,
         "thruster_lag": 106, "damping_scale": 107, "tether_drag+gyro_bias": 108}
TWO_EFFECTS_ALSO = {"gyro_bias": {"p_rad_s": 0.012, "q_rad_s": -0.008, "r_rad_s": 0.015}}


@pytest.fixture(scope="module")
def diagnosed(tmp_path_factory):
    """Fly every CI flight once and diagnose it (the tests below only read the outcome)."""
    tmp = tmp_path_factory.mktemp("hidden")
    vehicle = load_vehicle()
    cache = {}

    def get(effect: str):
        if effect not in cache:
            also = TWO_EFFECTS_ALSO if effect == "tether_drag+gyro_bias" else None
            first = effect.split("+")[0]
            truth = fly_hidden(first, SEEDS[effect], tmp / f"{first}.tlog", duration_s=DURATION_S, also=also)
            cache[effect] = (truth, diagnose(truth.path, vehicle, progress=False))
        return cache[effect]

    return get


def fitted(d) -> dict[str, float]:
    return dict(zip(d.chosen.params, map(float, d.chosen.theta)))


def assert_within(d, truth, rel=0.10):
    got = fitted(d)
    for name, value in truth.parameters.items():
        assert got[name] == pytest.approx(value, rel=rel), (name, got[name], value)


def test_flight_without_an_effect_is_diagnosed_none(diagnosed):
    truth, d = diagnosed("none")
    assert d.decision.effect == "none", d.decision.reason
    assert d.chosen is None
    assert d.gap_before.total < 1.3  # the nominal model explains it down to the sensor noise
    assert d.augmented is d.vehicle


def test_hidden_current_is_named_and_measured_within_2_cm_s(diagnosed):
    truth, d = diagnosed("current")
    assert d.decision.effect == "current", d.decision.reason
    got = fitted(d)
    for name, value in truth.parameters.items():
        assert abs(got[name] - value) <= 0.02, (name, got[name], value)


def test_hidden_buoyancy_offset_is_named_within_10_percent(diagnosed):
    truth, d = diagnosed("buoyancy_offset")
    assert d.decision.effect == "buoyancy_offset", d.decision.reason
    assert_within(d, truth)


def test_hidden_gyro_bias_is_named_within_10_percent_on_every_axis(diagnosed):
    truth, d = diagnosed("gyro_bias")
    assert d.decision.effect == "gyro_bias", d.decision.reason
    assert_within(d, truth)


def test_hidden_thruster_gain_is_named_within_10_percent_on_every_thruster(diagnosed):
    truth, d = diagnosed("thruster_gain")
    assert d.decision.effect == "thruster_gain", d.decision.reason
    assert_within(d, truth)


def test_hidden_damping_change_is_named_with_both_terms_and_says_which_it_could_not_separate(diagnosed):
    from rov_hil.diagnose.report import parameters_json

    truth, d = diagnosed("damping_scale")
    assert d.decision.effect == "damping_scale", d.decision.reason
    assert_within(d, truth)  # both terms of the degree of freedom, linear and quadratic
    params = parameters_json(d)
    for name, partner in d.chosen.tied.items():  # a 75 s flight may not separate them: said so
        assert params[name]["tied_to"] == partner and params[name]["value"] == params[partner]["value"]


def test_hidden_thruster_lag_is_named_within_10_percent(diagnosed):
    truth, d = diagnosed("thruster_lag")
    assert d.decision.effect == "thruster_lag", d.decision.reason
    assert_within(d, truth)


@pytest.mark.parametrize("effect", ["current", "buoyancy_offset", "gyro_bias", "thruster_gain", "thruster_lag"])
def test_adding_the_named_effect_halves_the_held_out_gap_and_worsens_no_channel(diagnosed, effect):
    _, d = diagnosed(effect)
    assert d.gap_after.total <= 0.5 * d.gap_before.total
    # "Worse" beyond 5%, where a channel already at the sensor-noise floor may move within 5% of it.
    assert channels_made_worse(d.gap_before, d.gap_after) == []


@pytest.mark.parametrize("effect", ["current", "thruster_gain"])
def test_the_95_percent_interval_brackets_the_estimate_and_the_candidates_are_all_scored(diagnosed, effect):
    truth, d = diagnosed(effect)
    for name, (lo, hi), value in zip(d.chosen.params, d.chosen.ci95, d.chosen.theta):
        if d.chosen.snapped.get(name):  # held at the vehicle file's value: no interval
            continue
        assert lo <= value <= hi
    assert {s.effect for s in d.scores} >= {"current", "buoyancy_offset", "cb_offset", "reverse_thrust_ratio",
                                            "thruster_lag", "thruster_gain", "damping_scale", "added_mass_scale",
                                            "gyro_bias", "tether_drag"}


def test_the_localisation_points_at_the_degrees_of_freedom_the_effect_acts_on(diagnosed):
    _, d = diagnosed("gyro_bias")
    # A rate-gyro bias shows in the rate channels, not in position or depth.
    worst = next(iter(d.before.channels))
    assert worst in ("p_rad_s", "q_rad_s", "r_rad_s")
    _, d = diagnosed("buoyancy_offset")
    dofs = sorted((v, k) for k, v in d.before.dof_total.items() if v is not None)
    assert dofs[-1][1] == "heave" or d.before.dof_by_regime["heave"]["thrusters off"] > 5.0


def test_a_flight_with_a_tethers_drag_and_a_gyro_bias_names_both_and_writes_both(diagnosed, tmp_path):
    from rov_hil.diagnose.report import write_report
    from rov_hil.model import load_vehicle

    truth, d = diagnosed("tether_drag+gyro_bias")
    assert d.effects == ["tether_drag", "gyro_bias"], (d.decision.reason, d.further_search)
    assert_within(d, truth)
    bias = d.further[0].fit
    for name, value in TWO_EFFECTS_ALSO["gyro_bias"].items():
        assert float(bias.theta[bias.params.index(name)]) == pytest.approx(value, rel=0.10)
    assert d.gap_after.total < d.further[0].gap_before.total < d.gap_before.total  # each one shrinks the gap
    js = write_report(d, tmp_path / "out", rrd=False)
    assert js["effects"] == ["tether_drag", "gyro_bias"] and js["further_effects"][0]["effect"] == "gyro_bias"
    written = load_vehicle(tmp_path / "out" / "vehicle.toml")  # as `hil sim --vehicle` reads it
    assert set(written.effects.active()) == {"tether_drag", "gyro_bias"}


def test_a_single_effect_found_down_to_the_noise_floor_stops_the_search(diagnosed):
    _, d = diagnosed("current")
    assert d.effects == ["current"] and "noise floor" in d.further_search


def test_an_effect_named_first_in_the_place_of_the_true_one_is_swapped_out(tmp_path):
    """A thruster lag with a CB offset (a flight of the blind bench's two-effect set, seed
    20311217): added mass, which also slows the response, is named first and the lag then
    closes only 13% of what is left (15% needed). The swap replaces it: exactly the two."""
    import random

    from rov_hil.diagnose.harness import draw_effect

    seed = 20311217
    offset = draw_effect("cb_offset", random.Random(seed + 1))
    truth = fly_hidden("thruster_lag", seed, tmp_path / "pair.tlog", duration_s=120.0, also={"cb_offset": offset})
    d = diagnose(truth.path, load_vehicle(), progress=False)
    assert sorted(d.effects) == ["cb_offset", "thruster_lag"], d.set_log
    assert any(line.startswith("swapped to cb_offset + thruster_lag") for line in d.set_log), d.set_log
    # The report says how the lag came in, and that the search's "none" was not the last word.
    lag = next((f for f in d.further if f.fit.effect == "thruster_lag"), None)
    assert lag is not None and lag.decision.reason.startswith("swapped in for added_mass_scale")
    assert "then swapped in for added_mass_scale" in d.further_search
    found = {f.effect: f for f in [d.chosen, *(x.fit for x in d.further)]}
    for effect, params in (("thruster_lag", truth.parameters), ("cb_offset", offset)):
        fit = found[effect]
        for name, value in params.items():
            assert float(fit.theta[fit.params.index(name)]) == pytest.approx(value, rel=0.10), (effect, name)
    assert d.gap_after.total < 1.2 and d.verdict == "named"
