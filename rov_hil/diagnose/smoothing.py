"""Savitzky-Golay smoothing on numpy: a local polynomial fit, centred, over a sliding window.

scipy.signal has it, but importing scipy.signal costs `hil diagnose` half a second on every
run for these few lines; tests hold this one to scipy's (mode "interp": the first and last
half-windows take the polynomial fitted to the first and last whole window).
"""

from __future__ import annotations

import numpy as np


def savgol_coefficients(window: int, order: int) -> np.ndarray:
    """Weights whose dot product with `window` samples is the fitted polynomial's value at
    the centre (window odd)."""
    half = window // 2
    x = np.arange(-half, half + 1, dtype=float)
    return np.linalg.pinv(np.vander(x, order + 1, increasing=True))[0]


def savgol_smooth(y: np.ndarray, window: int, order: int) -> np.ndarray:
    """Each sample replaced by the value at its place of the polynomial fitted over the
    window centred on it; near the ends, of the polynomial fitted to the end window."""
    y = np.asarray(y, dtype=float)
    half = window // 2
    if window % 2 == 0 or window <= order or len(y) < window:
        raise ValueError(f"a Savitzky-Golay window of {window} samples (order {order}) needs an odd "
                         f"window above the order and at least that many samples (got {len(y)})")
    out = np.empty_like(y)
    out[half:len(y) - half] = np.convolve(y, savgol_coefficients(window, order)[::-1], mode="valid")
    if half:
        x = np.arange(window, dtype=float)
        vander = np.vander(x, order + 1, increasing=True)
        hat = vander @ np.linalg.pinv(vander)  # the fitted values at every place of one window
        out[:half] = hat[:half] @ y[:window]
        out[len(y) - half:] = hat[window - half:] @ y[len(y) - window:]
    return out


__all__ = ["savgol_coefficients", "savgol_smooth"]
