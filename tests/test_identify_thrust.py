"""The thrust-bench fit: the model's thrust law recovered from synthetic bench data."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rov_hil.errors import UserError
from rov_hil.identify.plots import png_bytes, thrust_figure
from rov_hil.identify.thrust import fit_thrust, fit_thrust_by_thruster, thrust_law_N
from rov_hil.model.thrusters import ThrustLaw

SUPPLY_V = 12.0


def bench(k, deadband, ratio=None, noise_fraction=0.01, n=49, seed=0):
    """Synthetic bench: voltages across the supply range (both ways when ratio is given)."""
    rng = np.random.default_rng(seed)
    volts = np.linspace(0.0, SUPPLY_V, n)
    if ratio is not None:
        volts = np.concatenate([-volts[:0:-1], volts])
    truth = thrust_law_N(volts, k, deadband, 1.0 if ratio is None else ratio)
    sigma = noise_fraction * k * (SUPPLY_V - deadband)
    return volts, truth + rng.normal(0.0, sigma, volts.size)


@settings(max_examples=40, deadline=None)
@given(
    k=st.floats(0.2, 1.0),
    deadband=st.floats(1.5, 3.5),
    seed=st.integers(0, 2**32 - 1),
)
def test_thrust_fit_recovers_k_and_deadband_within_3_percent(k, deadband, seed):
    volts, thrust = bench(k, deadband, noise_fraction=0.001, seed=seed)
    fit = fit_thrust(volts, thrust)
    assert fit.k_N_per_V.value == pytest.approx(k, rel=0.03)
    assert fit.deadband_V.value == pytest.approx(deadband, rel=0.03)
    assert fit.reverse_ratio is None


@settings(max_examples=30, deadline=None)
@given(
    k=st.floats(0.2, 1.0),
    deadband=st.floats(1.5, 3.5),
    ratio=st.floats(0.4, 1.2),
    seed=st.integers(0, 2**32 - 1),
)
def test_thrust_fit_recovers_reverse_ratio_within_3_percent_when_reverse_data_exists(k, deadband, ratio, seed):
    volts, thrust = bench(k, deadband, ratio=ratio, noise_fraction=0.001, seed=seed)
    fit = fit_thrust(volts, thrust)
    assert fit.reverse_ratio is not None
    assert fit.reverse_ratio.value == pytest.approx(ratio, rel=0.03)
    assert fit.k_N_per_V.value == pytest.approx(k, rel=0.03)
    assert fit.deadband_V.value == pytest.approx(deadband, rel=0.03)


def test_paper_bench_with_one_percent_noise_gives_intervals_containing_the_truth():
    # The paper's thrusters: k = 0.373 N/V, no thrust below 2 V; a load cell with 1% noise.
    volts, thrust = bench(0.373, 2.0, ratio=0.8, noise_fraction=0.01, seed=7)
    fit = fit_thrust(volts, thrust)
    assert fit.k_N_per_V.contains(0.373)
    assert fit.deadband_V.contains(2.0)
    assert fit.reverse_ratio.contains(0.8)
    assert fit.k_N_per_V.value == pytest.approx(0.373, rel=0.03)
    assert fit.deadband_V.value == pytest.approx(2.0, rel=0.03)
    lo, hi = fit.k_N_per_V.ci95
    assert lo < fit.k_N_per_V.value < hi


def test_thrust_intervals_cover_the_truth_about_95_percent_of_the_time():
    # A wrong covariance (no residual variance, normal instead of t, a missing factor) shows
    # up here as coverage far from 95%. 300 benches: binomial sd of the coverage is 1.3%.
    trials = 300
    hits = np.zeros(3)
    for seed in range(trials):
        volts, thrust = bench(0.373, 2.0, ratio=0.8, noise_fraction=0.02, n=25, seed=seed)
        fit = fit_thrust(volts, thrust)
        hits += [fit.k_N_per_V.contains(0.373), fit.deadband_V.contains(2.0), fit.reverse_ratio.contains(0.8)]
    coverage = hits / trials
    assert np.all(coverage > 0.90), coverage
    assert np.all(coverage < 0.99), coverage


def test_intervals_narrow_as_the_noise_falls():
    wide = fit_thrust(*bench(0.373, 2.0, noise_fraction=0.02, seed=3)).k_N_per_V
    narrow = fit_thrust(*bench(0.373, 2.0, noise_fraction=0.002, seed=3)).k_N_per_V
    assert narrow.ci95[1] - narrow.ci95[0] < 0.2 * (wide.ci95[1] - wide.ci95[0])


def test_deadband_is_found_from_points_above_it_alone():
    # A bench that never went below 4 V still places the deadband by the line's intercept.
    volts = np.linspace(4.0, 12.0, 30)
    thrust = thrust_law_N(volts, 0.373, 2.0) + np.random.default_rng(1).normal(0, 0.003, volts.size)
    fit = fit_thrust(volts, thrust)
    assert fit.deadband_V.value == pytest.approx(2.0, rel=0.03)


@settings(max_examples=50, deadline=None)
@given(
    k=st.floats(0.05, 2.0),
    deadband=st.floats(0.0, 5.0),
    ratio=st.floats(0.1, 2.0),
    volts=st.lists(st.floats(-12.0, 12.0), min_size=1, max_size=20),
)
def test_fitted_law_is_the_law_the_model_flies(k, deadband, ratio, volts):
    # What the bench fits must be what rov_hil.model.thrusters applies, or --write would lie.
    law = ThrustLaw(k, deadband, ratio, gains=(1.0,))
    model = [law.thrust_N([v])[0] for v in volts]
    np.testing.assert_allclose(thrust_law_N(volts, k, deadband, ratio), model, rtol=1e-12, atol=1e-12)


def test_each_thruster_gets_its_own_fit():
    volts_a, thrust_a = bench(0.373, 2.0, noise_fraction=0.002, seed=1)
    volts_b, thrust_b = bench(0.30, 2.5, noise_fraction=0.002, seed=2)
    volts = np.concatenate([volts_a, volts_b])
    thrust = np.concatenate([thrust_a, thrust_b])
    names = ["port"] * volts_a.size + ["starboard"] * volts_b.size
    fits = fit_thrust_by_thruster(volts, thrust, names)
    assert list(fits) == ["port", "starboard"]
    assert fits["port"].k_N_per_V.value == pytest.approx(0.373, rel=0.03)
    assert fits["starboard"].k_N_per_V.value == pytest.approx(0.30, rel=0.03)
    assert fits["starboard"].deadband_V.value == pytest.approx(2.5, rel=0.03)


def test_json_names_values_as_the_vehicle_file_does():
    fit = fit_thrust(*bench(0.373, 2.0, ratio=0.8, seed=4))
    doc = fit.as_json()
    assert set(doc) == {"k_N_per_V", "deadband_V", "reverse_ratio"}
    for entry in doc.values():
        assert set(entry) == {"value", "ci95"}
        assert entry["ci95"][0] <= entry["value"] <= entry["ci95"][1]
    assert "reverse_ratio" not in fit_thrust(*bench(0.373, 2.0, seed=4)).as_json()


def test_thrust_plot_has_the_data_and_the_fit_in_it():
    volts, thrust = bench(0.373, 2.0, ratio=0.8, seed=5)
    fit = fit_thrust(volts, thrust)
    fig = thrust_figure({"": (volts, thrust)}, {"": fit}, "bench")
    ax = fig.axes[0]
    np.testing.assert_allclose(ax.collections[0].get_offsets(), np.column_stack([volts, thrust]))
    (fit_line,) = [line for line in ax.get_lines() if "fit" in line.get_label()]
    x, y = fit_line.get_data()
    np.testing.assert_allclose(y, fit.thrust_N(x))
    assert x.min() <= volts.min() and x.max() >= volts.max()
    png = png_bytes(fig)
    assert png.startswith(b"\x89PNG") and len(png) > 10_000


# --- bad input: one clear line ------------------------------------------------------------


def _message(volts, thrust) -> str:
    with pytest.raises(UserError) as info:
        fit_thrust(volts, thrust, where="BENCH.csv")
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("BENCH.csv")
    return msg


def test_too_few_points_is_refused():
    assert "need at least 4" in _message([3.0, 6.0, 9.0], [0.37, 1.49, 2.61])


def test_all_points_inside_the_deadband_is_refused():
    volts = np.linspace(0.0, 1.9, 12)
    assert "inside the deadband" in _message(volts, np.zeros(12))
    noisy = np.random.default_rng(0).normal(0.0, 0.02, 12)
    assert "inside the deadband" in _message(volts, noisy)


@pytest.mark.parametrize("seed", range(40))
def test_pure_load_cell_noise_is_never_taken_for_a_thrust_law(seed):
    volts = np.linspace(-1.9, 1.9, 20)
    noise = np.random.default_rng(seed).normal(0.0, 0.03, volts.size)
    with pytest.raises(UserError, match="deadband"):
        fit_thrust(volts, noise)


def test_positive_thrust_at_negative_voltage_is_refused_with_the_sign_rule():
    volts, thrust = bench(0.373, 2.0, ratio=0.8, seed=6)
    assert "negative numbers" in _message(volts, np.abs(thrust))


def test_thrust_falling_with_voltage_is_refused():
    volts, thrust = bench(0.373, 2.0, seed=6)
    assert "does not rise" in _message(volts, -thrust)


def test_only_negative_voltages_is_refused():
    volts, thrust = bench(0.373, 2.0, ratio=0.8, seed=6)
    neg = volts < 0
    assert "no positive voltages" in _message(volts[neg], thrust[neg])


def test_reverse_points_all_inside_the_deadband_are_refused():
    volts, thrust = bench(0.373, 2.0, seed=6)
    volts = np.concatenate([volts, [-0.5, -1.0, -1.5]])
    thrust = np.concatenate([thrust, [0.0, 0.0, 0.0]])
    assert "reverse" in _message(volts, thrust)
