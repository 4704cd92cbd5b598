"""The term search on its own: residual forces at the measured states, the sparse regression
over the catalogue, what the gap follows, and the harness's effects outside the library."""

from __future__ import annotations

import random

import numpy as np
import pytest

from rov_hil.diagnose.data import prepare
from rov_hil.diagnose.follows import follows, follows_words
from rov_hil.diagnose.outside import EXPECTED_TERMS, OUTSIDE_EFFECTS, draw_outside, fly_outside
from rov_hil.diagnose.regression import find_terms, sparse_terms
from rov_hil.diagnose.segments import plan_segments
from rov_hil.diagnose.terms import ResidualForces, residual_forces
from rov_hil.link.flightlog import read_flight
from rov_hil.model import load_vehicle
from rov_hil.model.force_terms import N_TERMS, TERM_INDEX


@pytest.fixture(scope="module")
def outside(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("outside")
    vehicle = load_vehicle()
    cache = {}

    def get(effect: str, seed: int = 11):
        if effect not in cache:
            truth = fly_outside(effect, seed, tmp / f"{effect}.tlog", duration_s=60.0)
            data = prepare(read_flight(truth.path), vehicle)
            plan = plan_segments(data)
            cache[effect] = (truth, residual_forces(data, vehicle, plan))
        return cache[effect]

    return get


def test_hull_lift_is_found_as_u_abs_u_in_sway_and_yaw_within_10_percent(outside):
    truth, rf = outside("hull_lift")
    fits = find_terms(rf)
    assert fits["sway"].terms == ("u_abs_u",), fits["sway"].words()
    assert fits["yaw"].terms == ("u_abs_u",), fits["yaw"].words()
    assert fits["sway"].coef[0] == pytest.approx(truth.parameters["side_N_s2_m2"], rel=0.10)
    assert fits["yaw"].coef[0] == pytest.approx(truth.parameters["yaw_N_m_s2_m2"], rel=0.10)
    lo, hi = fits["sway"].ci95[0]
    assert lo <= fits["sway"].coef[0] <= hi
    assert "surge speed u" in follows_words(rf, "sway")


def test_a_compressible_float_is_found_as_a_heave_force_that_follows_depth(outside):
    truth, rf = outside("compressible_float")
    fit = find_terms(rf)["heave"]
    assert "depth_m" in fit.terms and fit.explained > 0.8, fit.words()
    k = fit.coef[fit.terms.index("depth_m")]
    # Boyle's law at 5-8 m: d(lost buoyancy)/d(depth) = rho g V0 (10.33 + 5) / (10.33 + d)^2.
    slope_at_start = 1000 * 9.81 * truth.parameters["air_volume_l"] / 1000 / 15.33
    assert 0.4 * slope_at_start < k <= 1.05 * slope_at_start
    assert follows(rf, "heave")[0].term == "depth_m"


def test_the_wash_of_the_vertical_thruster_is_a_pitch_moment_on_its_relay(outside):
    truth, rf = outside("vertical_wash")
    fit = find_terms(rf)["pitch"]
    assert fit.terms == ("relay_vertical",), fit.words()
    assert fit.coef[0] == pytest.approx(truth.parameters["pitch_N_m"], rel=0.10)


def test_pure_noise_gives_no_term():
    rng = np.random.default_rng(5)
    W = 600
    seg = np.repeat(np.arange(60), 10)
    theta = rng.normal(size=(W, N_TERMS))
    theta[:, TERM_INDEX["constant"]] = 1.0
    rf = ResidualForces(("surge",), np.arange(W) * 0.1, seg, seg % 3 == 2, {"surge": rng.normal(0, 0.1, W)},
                        theta, np.ones(N_TERMS, dtype=bool), {"surge": 10.0})
    assert sparse_terms(rf, "surge").terms == ()


@pytest.mark.parametrize("effect", OUTSIDE_EFFECTS)
def test_the_outside_effects_draw_plausible_magnitudes(effect):
    rng = random.Random(3)
    for _ in range(10):
        params = draw_outside(effect, rng)
        assert params and all(np.isfinite(v) and v != 0 for v in params.values())
    assert effect in EXPECTED_TERMS
