"""Added mass from geometry (paper eq. 13, Table 2) and the half-inertia rule (Table 3)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rov_hil.errors import UserError
from rov_hil.identify.added_mass import (
    Component,
    components_added_mass_kg,
    eq13_added_mass_kg,
    estimate_added_mass,
    half_inertia_rule,
    lamb_coefficients,
)
from rov_hil.model.vehicle import load_vehicle

VEHICLE = load_vehicle()
RHO = 1000.0


def test_half_inertia_rule_reproduces_the_papers_table_3():
    # Table 3 halves the inertias as it prints them (0.067, 0.091, 0.05); it shows 0.0455 as 0.045.
    kp, mq, nr = half_inertia_rule((0.067, 0.091, 0.05))
    assert kp == pytest.approx(0.0335)
    assert mq == pytest.approx(0.0455) and round(mq, 3) == pytest.approx(0.045, abs=1e-3)
    assert nr == pytest.approx(0.025)
    # From Table 5's measured inertias (the vehicle file), within Table 3's rounding.
    assert half_inertia_rule(VEHICLE.inertia_kg_m2) == pytest.approx((0.0335, 0.045, 0.025), rel=0.015)


def test_estimate_reports_half_inertia_beside_the_files_table_3_values():
    est = estimate_added_mass(VEHICLE)
    assert est.half_inertia_kg_m2 == pytest.approx(tuple(0.5 * i for i in VEHICLE.inertia_kg_m2))
    assert est.file_values == pytest.approx((1.251, 1.919, 2.11, 0.0335, 0.045, 0.025))
    assert est.half_inertia_kg_m2 == pytest.approx(est.file_values[3:], rel=0.015)


@settings(max_examples=60)
@given(radius=st.floats(0.01, 2.0))
def test_eq13_for_a_circle_is_the_added_mass_of_a_sphere(radius):
    # The check that fixes the reading of the garbled eq. 13: a = b = diameter gives (2/3) rho pi r^3.
    assert eq13_added_mass_kg(2 * radius, 2 * radius, RHO) == pytest.approx(2 / 3 * RHO * math.pi * radius**3)


@settings(max_examples=60)
@given(a=st.floats(0.01, 2.0), b=st.floats(0.01, 2.0), scale=st.floats(0.1, 10.0))
def test_eq13_is_symmetric_and_scales_as_a_volume(a, b, scale):
    m = eq13_added_mass_kg(a, b, RHO)
    assert eq13_added_mass_kg(b, a, RHO) == pytest.approx(m)
    assert eq13_added_mass_kg(scale * a, scale * b, RHO) == pytest.approx(scale**3 * m)


def test_lamb_coefficients_of_a_sphere_and_a_prolate_spheroid():
    assert lamb_coefficients(1.0, 1.0, 1.0) == pytest.approx((2 / 3, 2 / 3, 2 / 3))
    # Prolate spheroid, semi-axes 2:1:1, closed form (Lamb, Hydrodynamics, art. 373).
    e = math.sqrt(1 - 0.25)
    alpha = 2 * (1 - e * e) / e**3 * (0.5 * math.log((1 + e) / (1 - e)) - e)
    coeffs = lamb_coefficients(2.0, 1.0, 1.0)
    assert coeffs[0] == pytest.approx(alpha, rel=1e-6)
    assert sum(coeffs) == pytest.approx(2.0)
    # The classic longitudinal added-mass coefficient k1 of a 2:1 spheroid is 0.210.
    assert alpha / (2 - alpha) == pytest.approx(0.210, abs=0.001)


def test_envelope_estimate_bounds_the_papers_table_2_from_above():
    # A solid block of the envelope's size carries more water than the open frame does.
    est = estimate_added_mass(VEHICLE)
    for envelope, paper in zip(est.eq13_envelope_kg, (1.251, 1.919, 2.11)):
        assert envelope > paper
    # Projected areas grow surge < sway < heave, and so does eq. 13.
    assert est.eq13_envelope_kg[0] < est.eq13_envelope_kg[1] < est.eq13_envelope_kg[2]


def test_ellipsoid_estimate_is_the_order_of_the_papers_table_2():
    est = estimate_added_mass(VEHICLE)
    for ellipsoid, paper in zip(est.ellipsoid_kg, (1.251, 1.919, 2.11)):
        assert paper / 3 < ellipsoid < paper * 3
    # The flatter the face a direction pushes, the more water it carries: heave > sway > surge.
    assert est.ellipsoid_kg[0] < est.ellipsoid_kg[1] < est.ellipsoid_kg[2]


def test_components_are_summed_per_axis_with_their_count():
    pipe = Component("frame pipe", "surge", 0.02, 0.29, count=2)
    float_ = Component("float", "surge", 0.08, 0.30)
    got = components_added_mass_kg([pipe, float_, Component("float", "heave", 0.1, 0.3)], RHO)
    assert got["surge"] == pytest.approx(2 * eq13_added_mass_kg(0.02, 0.29, RHO) + eq13_added_mass_kg(0.08, 0.30, RHO))
    assert set(got) == {"surge", "heave"}


def test_a_component_on_a_rotational_axis_is_refused():
    with pytest.raises(UserError, match="axis must be one of surge, sway, heave"):
        components_added_mass_kg([Component("float", "roll", 0.1, 0.2)], RHO)


def test_estimate_json_is_keyed_as_the_vehicle_file():
    doc = estimate_added_mass(VEHICLE).as_json()
    assert list(doc) == ["X_udot_kg", "Y_vdot_kg", "Z_wdot_kg", "K_pdot_kg_m2", "M_qdot_kg_m2", "N_rdot_kg_m2"]
    assert doc["K_pdot_kg_m2"]["half_inertia"] == pytest.approx(0.5 * VEHICLE.inertia_kg_m2[0])
    assert doc["X_udot_kg"]["file"] == 1.251
