"""The tank-test fit: linear and quadratic damping per axis from synthetic drag data."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rov_hil.errors import UserError
from rov_hil.identify.drag import (
    DRAG_AXES,
    drag_coefficient,
    fit_drag,
    fit_drag_axis,
    quadratic_drag_coefficient,
    reference_geometry,
)
from rov_hil.identify.plots import drag_figure, png_bytes
from rov_hil.model.vehicle import load_vehicle

VEHICLE = load_vehicle()


def tank(lin, quad, noise_fraction=0.01, top=1.0, n=30, seed=0, two_way=False):
    """Channel speeds up to `top`, force = lin*s + quad*s|s| plus noise of a fraction of the largest."""
    rng = np.random.default_rng(seed)
    speed = np.linspace(0.05 * top, top, n)
    if two_way:
        speed = np.concatenate([-speed[::-1], speed])
    force = lin * speed + quad * speed * np.abs(speed)
    sigma = noise_fraction * np.max(np.abs(force))
    return speed, force + rng.normal(0.0, sigma, speed.size)


@settings(max_examples=50, deadline=None)
@given(
    axis=st.sampled_from(list(DRAG_AXES)),
    quad=st.floats(0.05, 40.0),
    lin_ratio=st.floats(0.05, 0.2),
    seed=st.integers(0, 2**32 - 1),
)
def test_drag_fit_recovers_linear_and_quadratic_damping_within_3_percent(axis, quad, lin_ratio, seed):
    lin = lin_ratio * quad
    top = 2.0 if axis in ("roll", "pitch", "yaw") else 1.0
    speed, force = tank(lin, quad, noise_fraction=0.0002, top=top, n=40, seed=seed)
    fit = fit_drag_axis(speed, force, axis)
    assert fit.linear.value == pytest.approx(lin, rel=0.03)
    assert fit.quadratic.value == pytest.approx(quad, rel=0.03)
    assert fit.held_at_zero == ()


def test_vehicle_file_damping_with_half_percent_noise_gives_intervals_containing_the_truth():
    for i, axis in enumerate(DRAG_AXES):
        lin, quad = VEHICLE.damping_linear[i], VEHICLE.damping_quadratic[i]
        top = 2.0 if axis in ("roll", "pitch", "yaw") else 1.0
        # Seeded, so deterministic; how often intervals miss is the next test's business.
        fit = fit_drag_axis(*tank(lin, quad, noise_fraction=0.005, top=top, seed=100 + i), axis)
        assert fit.linear.contains(lin), (axis, fit.linear)
        assert fit.quadratic.contains(quad), (axis, fit.quadratic)
        # The quadratic term dominates a channel test, so it is the well-determined one.
        assert fit.quadratic.value == pytest.approx(quad, rel=0.03)


def test_drag_intervals_cover_the_truth_about_95_percent_of_the_time():
    trials = 400
    hits = np.zeros(2)
    for seed in range(trials):
        fit = fit_drag_axis(*tank(1.0, 10.88, noise_fraction=0.02, n=12, seed=seed), "surge")
        hits += [fit.linear.contains(1.0), fit.quadratic.contains(10.88)]
    coverage = hits / trials
    assert np.all(coverage > 0.90), coverage
    assert np.all(coverage < 0.99), coverage


def test_two_way_test_fits_the_same_coefficients_as_one_way():
    speed, force = tank(1.5, 18.0, noise_fraction=0.002, seed=3, two_way=True)
    fit = fit_drag_axis(speed, force, "sway")
    assert fit.linear.value == pytest.approx(1.5, rel=0.03)
    assert fit.quadratic.value == pytest.approx(18.0, rel=0.03)
    np.testing.assert_allclose(fit.force(-speed), -fit.force(speed))


def test_a_negative_linear_term_is_held_at_zero_and_the_quadratic_refitted():
    # Pure quadratic drag; with noise the free fit often wants a small negative linear term,
    # which the vehicle file would refuse.
    held = 0
    for seed in range(30):
        fit = fit_drag_axis(*tank(0.0, 10.0, noise_fraction=0.02, seed=seed), "surge")
        assert fit.linear.value >= 0 and fit.linear.ci95[0] >= 0
        if fit.held_at_zero:
            held += 1
            assert fit.held_at_zero == ("linear",)
            assert fit.linear.value == 0.0 and fit.linear.ci95[1] > 0
            assert fit.quadratic.value == pytest.approx(10.0, rel=0.05)
    assert held > 0


def test_fit_drag_fits_each_axis_present_in_order():
    s1, f1 = tank(1.0, 10.88, seed=1)
    s2, f2 = tank(0.05, 0.2, top=2.0, seed=2)
    axes = ["Yaw"] * s2.size + ["surge"] * s1.size
    fits = fit_drag(axes, np.concatenate([s2, s1]), np.concatenate([f2, f1]))
    assert list(fits) == ["yaw", "surge"]
    assert fits["surge"].vehicle_keys() == ("Xu", "Xuu")
    assert fits["yaw"].vehicle_keys() == ("Nr", "Nrr")
    assert fits["yaw"].quadratic.value == pytest.approx(0.2, rel=0.05)


def test_reference_areas_are_the_documented_envelope_faces():
    assert reference_geometry(VEHICLE, "surge") == pytest.approx((0.400 * 0.225, None))
    assert reference_geometry(VEHICLE, "sway")[0] == pytest.approx(0.480 * 0.225)
    assert reference_geometry(VEHICLE, "heave")[0] == pytest.approx(0.480 * 0.400)
    assert reference_geometry(VEHICLE, "yaw") == pytest.approx((0.480 * 0.225, 0.240))


@settings(max_examples=40, deadline=None)
@given(axis=st.sampled_from(list(DRAG_AXES)), quad=st.floats(0.01, 50.0), speed=st.floats(0.01, 3.0))
def test_pure_quadratic_drag_has_a_constant_drag_coefficient(axis, quad, speed):
    area, arm = reference_geometry(VEHICLE, axis)
    scale = 0.5 * VEHICLE.rho_kg_m3 * area * (arm**3 if arm else 1.0)
    cd = drag_coefficient(VEHICLE, axis, [speed, 2 * speed], [quad * speed**2, quad * 4 * speed**2])
    np.testing.assert_allclose(cd, quad / scale, rtol=1e-9)


def test_surge_drag_coefficient_of_the_papers_xuu_is_about_a_quarter():
    # Xuu = 10.88 (paper, CFD) over the 0.4 m x 0.225 m frontal envelope: Cd = 2*10.88/(1000*0.09).
    fit = fit_drag_axis(*tank(1.0, 10.88, noise_fraction=0.001, seed=0), "surge")
    cd = quadratic_drag_coefficient(VEHICLE, fit)
    assert cd.value == pytest.approx(2 * 10.88 / (1000 * 0.09), rel=0.01)
    assert cd.ci95[0] < cd.value < cd.ci95[1]


def test_drag_plot_has_experiment_cfd_and_fit_in_it():
    s_exp, f_exp = tank(1.0, 10.88, seed=1)
    s_cfd, f_cfd = s_exp, 1.05 * (1.0 * s_exp + 10.88 * s_exp**2)
    fit = fit_drag_axis(s_exp, f_exp, "surge")
    fig = drag_figure(VEHICLE, {"surge": {"experiment": (s_exp, f_exp), "cfd": (s_cfd, f_cfd)}}, {"surge": fit}, "t")
    force_ax, cd_ax = fig.axes
    offsets = [c.get_offsets() for c in force_ax.collections]
    np.testing.assert_allclose(offsets[0], np.column_stack([s_exp, f_exp]))
    np.testing.assert_allclose(offsets[1], np.column_stack([s_cfd, f_cfd]))
    (line,) = force_ax.get_lines()
    x, y = line.get_data()
    np.testing.assert_allclose(y, fit.force(x))
    cd_points = cd_ax.collections[0].get_offsets()
    np.testing.assert_allclose(cd_points[:, 1], drag_coefficient(VEHICLE, "surge", s_exp, f_exp))
    labels = {t.get_text().split(":")[0] for t in force_ax.get_legend().get_texts()}
    assert labels == {"experiment", "CFD", "fit"}
    assert len(png_bytes(fig)) > 10_000


# --- bad input: one clear line ------------------------------------------------------------


def _message(axes, speed, force, lines=None) -> str:
    with pytest.raises(UserError) as info:
        fit_drag(axes, speed, force, lines, where="TANK.csv")
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("TANK.csv")
    return msg


def test_a_stray_negative_speed_on_a_positive_axis_is_refused_naming_its_line():
    speed, force = tank(1.0, 10.88, seed=0)
    speed[5] = -speed[5]
    lines = list(range(2, speed.size + 2))
    msg = _message(["surge"] * speed.size, speed, force, lines)
    assert "line 7" in msg and "negative speed" in msg and "surge" in msg


def test_too_few_points_on_an_axis_is_refused():
    msg = _message(["heave"] * 2, [0.3, 0.6], [3.0, 11.0])
    assert "heave" in msg and "need at least 3" in msg
    # Three points at one speed cannot separate the two terms either.
    assert "need at least 3" in _message(["heave"] * 3, [0.5, 0.5, 0.5], [8.0, 8.1, 7.9])


def test_an_unknown_axis_is_refused_with_a_suggestion():
    msg = _message(["surge", "swya", "surge"], [0.1, 0.2, 0.3], [0.2, 0.5, 1.2], [2, 3, 4])
    assert "line 3" in msg and "did you mean 'sway'" in msg


def test_force_against_the_speed_is_refused():
    speed, force = tank(1.0, 10.88, seed=0)
    assert "sign of the speed" in _message(["surge"] * speed.size, speed, -force)
