"""Linear and quadratic damping multipliers: fitted apart when the flight separates them,
tied (one multiplier on both terms) when it cannot."""

from __future__ import annotations

import numpy as np

from rov_hil.diagnose.candidates import DAMPING_PARAMS, Candidate, expand_ties
from rov_hil.diagnose.fit import tie_plan


def _pair(info: np.ndarray) -> Candidate:
    return Candidate("damping_scale", ("surge_linear", "surge_quadratic"), (1.0, 1.0), (0.1, 0.1), (8.0, 8.0),
                     (0.02, 0.02), (0.5, 0.5), lambda th: dict(zip(("surge_linear", "surge_quadratic"), th)),
                     ties=(1, -1))


def test_separable_linear_and_quadratic_terms_are_fitted_apart():
    info = np.array([[400.0, 100.0], [100.0, 900.0]])  # weakly correlated, both well informed
    free, _, tie = tie_plan(_pair(info), info, threshold=25.0)
    assert free.tolist() == [True, True] and tie.tolist() == [-1, -1]


def test_terms_a_flight_cannot_tell_apart_are_tied_and_move_as_one():
    # Nearly collinear: each alone looks informative, but not once the other has taken its share.
    info = np.array([[400.0, 599.0], [599.0, 900.0]])
    free, rise, tie = tie_plan(_pair(info), info, threshold=25.0)
    assert free.tolist() == [False, True] and tie.tolist() == [1, -1]
    assert rise[1] >= 900.0 * 0.25  # the common multiplier shows at least as much as the quadratic alone


def test_a_pair_the_flight_does_not_show_at_all_stays_unrevealed():
    info = np.array([[1.0, 0.5], [0.5, 2.0]])
    free, _, tie = tie_plan(_pair(info), info, threshold=25.0)
    assert not free.any()


def test_a_tied_parameter_takes_its_partners_value():
    assert expand_ties([0.3, 1.7], [(0, 1)]).tolist() == [1.7, 1.7]


def test_the_damping_candidate_carries_both_terms_of_every_degree_of_freedom():
    assert tuple(f"{d}_{k}" for d in ("surge", "sway", "heave", "roll", "pitch", "yaw")
                                   for k in ("linear", "quadratic")) == DAMPING_PARAMS
