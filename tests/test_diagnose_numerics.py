"""The diagnosis's own numerics stand in for library ones (for speed); they must agree."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.signal import savgol_coeffs, savgol_filter

from rov_hil.core.attitude import wrap_pi
from rov_hil.diagnose.smoothing import savgol_coefficients, savgol_smooth


@pytest.mark.parametrize("n, window, order", [(100, 13, 2), (1000, 25, 2), (13, 13, 2), (50, 5, 3), (40, 3, 1)])
def test_savitzky_golay_smoothing_is_scipys(n, window, order):
    y = np.cumsum(np.random.default_rng(n).normal(size=n))
    want = savgol_filter(y, window, order, mode="interp")
    assert np.max(np.abs(savgol_smooth(y, window, order) - want)) <= 1e-12 * np.max(np.abs(want))
    assert np.allclose(savgol_coefficients(window, order), savgol_coeffs(window, order)[::-1], rtol=0, atol=1e-14)


def test_a_window_the_signal_cannot_hold_is_refused_in_words():
    with pytest.raises(ValueError, match="odd window"):
        savgol_smooth(np.zeros(10), 12, 2)
    with pytest.raises(ValueError, match="at least that many samples"):
        savgol_smooth(np.zeros(4), 5, 2)


@settings(max_examples=200, deadline=None)
@given(arrays(np.float64, st.integers(1, 64), elements=st.floats(allow_nan=True, allow_infinity=True, width=64)))
def test_wrapping_angles_is_numpys_remainder_to_the_last_bit(angle_rad):
    with np.errstate(invalid="ignore"):  # inf has no remainder: NaN, as numpy says
        want = (angle_rad + np.pi) % (2.0 * np.pi) - np.pi
        got = wrap_pi(angle_rad)
    assert np.array_equal(got, want, equal_nan=True)
    assert np.array_equal(np.signbit(got), np.signbit(want))
    assert float(wrap_pi(4.0)) == (4.0 + np.pi) % (2.0 * np.pi) - np.pi
