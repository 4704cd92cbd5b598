"""The catalogue grown where physics needs it: the swell's period from the residual's spectrum,
and physics that changes during the flight (the two-phase candidate's pieces)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rov_hil.diagnose.changes import changed
from rov_hil.diagnose.periodic import find_swell, with_swell
from rov_hil.diagnose.terms import ResidualForces
from rov_hil.model import load_vehicle
from rov_hil.model.force_terms import N_TERMS, SWELL_TERMS


def _forces(period_s: float, decay_m: float, amp_N: float, seed: int) -> ResidualForces:
    """Residual heave force of a swell seen through 0.5 s windows of 3 s segments, with noise."""
    rng = np.random.default_rng(seed)
    dt, n_w = 0.02, 25
    grid_t = np.arange(0.0, 180.0, dt) + 0.5 * dt
    depth = 1.0 + 0.6 * np.sin(2 * np.pi * grid_t / 37.0)
    force_grid = amp_N * np.sin(2 * np.pi * grid_t / period_s + 0.4) * np.exp(-depth / decay_m)
    starts = np.array([i for s0 in range(0, len(grid_t) - 150, 150) for i in range(s0, s0 + 150 - n_w + 1, 5)])
    cum = np.concatenate([[0.0], np.cumsum(force_grid)])
    y = (cum[starts + n_w] - cum[starts]) / n_w + rng.normal(0.0, 0.05 * amp_N + 0.01, len(starts))
    seg = starts // 150
    rf = ResidualForces(("heave",), grid_t[starts] + 0.25, seg, seg % 3 == 2, {"heave": y},
                        np.zeros((len(starts), N_TERMS)), np.zeros(N_TERMS, dtype=bool), {"heave": 5.0},
                        {"heave": 0.01}, starts, n_w, grid_t, depth)
    return rf


@settings(max_examples=12, deadline=None)
@given(period=st.floats(2.0, 12.0), decay=st.sampled_from([0.5, 1.0, 2.0]), seed=st.integers(0, 1000))
def test_a_swells_period_is_found_from_the_residuals_spectrum(period, decay, seed):
    swell = find_swell(_forces(period, decay, 0.8, seed))
    assert swell is not None and swell.dof == "heave"
    # within the phase's tolerance over the flight: a tenth of a cycle over 180 s
    assert abs(swell.period_s - period) < 0.1 * period**2 / 180.0 + 1e-3


def test_the_swells_columns_join_the_terms_with_its_settings():
    rf = _forces(4.0, 1.0, 0.8, 1)
    swell = find_swell(rf)
    out = with_swell(rf, swell)
    assert all(out.usable[j] for j in SWELL_TERMS) and not rf.usable[list(SWELL_TERMS)].any()
    assert out.settings == {"swell.period_s": swell.period_s, "swell.decay_m": swell.decay_m}
    r = np.corrcoef(out.theta[:, SWELL_TERMS[0]] * np.cos(0.4) + out.theta[:, SWELL_TERMS[1]] * np.sin(0.4),
                    rf.force["heave"])[0, 1]
    assert r > 0.9


def test_noise_alone_has_no_swell():
    rf = _forces(4.0, 1.0, 0.0, 2)
    assert find_swell(rf) is None


def test_a_changed_candidate_flies_the_earlier_values_before_its_time_and_the_later_after(tmp_path):
    from rov_hil.diagnose.candidates import library
    from rov_hil.diagnose.data import prepare
    from rov_hil.diagnose.harness import fly_hidden
    from rov_hil.link.flightlog import read_flight

    vehicle = load_vehicle()
    fly_hidden("none", 5, tmp_path / "f.tlog", duration_s=30.0)
    data = prepare(read_flight(tmp_path / "f.tlog"), vehicle)
    gain = next(c for c in library(vehicle, data)[0] if c.effect == "thruster_gain")
    two = changed(gain, 60.0)
    theta = np.array([0.6] + [1.0] * (2 * gain.k - 1))  # after: port 0.6; before: all 1.0
    variant = two.variant(vehicle, theta)
    assert variant.vehicle_at(10.0).effects.get("thruster_gain", "port") == 1.0
    assert variant.vehicle_at(61.0).effects.get("thruster_gain", "port") == 0.6
    assert two.vehicle(vehicle, theta).effects.get("thruster_gain", "port") == 0.6  # the file keeps the later


def test_a_swells_sine_and_cosine_are_fitted_and_pruned_as_one_wave_with_its_settings_beside():
    from rov_hil.diagnose.joint import extra_force_candidate, with_free_swell
    from rov_hil.diagnose.regression import TermFit
    from rov_hil.diagnose.search import _term_groups

    wave = {"swell.period_s": 4.2, "swell.decay_m": 0.8}
    alone = TermFit("heave", ("swell_cos",), np.array([0.5]), np.array([[0.4, 0.6]]), 0.1, 1.0, settings=wave)
    cand = extra_force_candidate(load_vehicle(), [alone])
    assert cand.params == ("heave.swell_cos", "heave.swell_sin")  # the one-standard-error rule kept one
    assert cand.to_effect(np.array([0.5, 0.0])) == {"heave.swell_cos": 0.5, "heave.swell_sin": 0.0, **wave}

    tuned = with_free_swell(cand, np.array([0.5, -0.1]))
    assert tuned.params[2:] == ("swell.period_s", "swell.decay_m") and tuned.start == (0.5, -0.1, 4.2, 0.8)
    assert tuned.lo[2] == pytest.approx(4.2 * 0.97) and tuned.hi[2] == pytest.approx(4.2 * 1.03)
    assert tuned.to_effect(np.array([0.5, -0.1, 4.25, 0.7]))["swell.period_s"] == 4.25

    groups, kept_with_swell = _term_groups(("heave.swell_sin", "surge.u_abs_u", "heave.swell_cos", *wave))
    assert groups == [[0, 2], [1]] and kept_with_swell == [3, 4]
