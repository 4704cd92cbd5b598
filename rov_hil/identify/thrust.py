"""Thrust-bench fit: the model's thrust law from thrust measured against supply voltage.

The law is the one of rov_hil.model.thrusters (paper Section 4.3, Fig. 16):
    T = k * sign(V) * max(|V| - V0, 0), times reverse_ratio when V < 0.
It is linear in k and k*reverse_ratio once the deadband V0 is fixed, so the fit profiles V0
on a grid (a global start no local optimiser can miss) and then refines all parameters
together by nonlinear least squares; the intervals come from the covariance at the optimum.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from rov_hil.core.thrust import thrust_N_array
from rov_hil.errors import UserError
from rov_hil.identify.stats import Estimate, estimates_from_jacobian

# A fitted thrust below this many residual standard deviations is indistinguishable from the
# load cell's noise: the data then say nothing about k (all points inside the deadband).
_SIGNAL_TO_NOISE_MIN = 5.0
# A thrust bench's columns and the range a reading can have (a bilge-pump thruster on a
# 12-48 V supply gives a few newtons; anything beyond these is a unit or a column mistake).
BENCH_COLUMNS = {"voltage_V": (-100.0, 100.0), "thrust_N": (-1000.0, 1000.0)}
_GRID_POINTS = 400


def thrust_law_N(voltage_V, k_N_per_V: float, deadband_V: float, reverse_ratio: float = 1.0) -> np.ndarray:
    """Thrust [N] of the model's law for supply voltages [V] (array in, array out)."""
    return thrust_N_array(voltage_V, k_N_per_V, deadband_V, reverse_ratio)


@dataclass(frozen=True)
class ThrustFit:
    """The fitted thrust law: k [N/V], deadband [V], reverse ratio (None without reverse data)."""

    k_N_per_V: Estimate
    deadband_V: Estimate
    reverse_ratio: Estimate | None
    n_points: int
    n_above_deadband: int
    rms_residual_N: float

    def thrust_N(self, voltage_V) -> np.ndarray:
        """Thrust [N] the fitted law predicts at these voltages [V]."""
        ratio = self.reverse_ratio.value if self.reverse_ratio is not None else 1.0
        return thrust_law_N(voltage_V, self.k_N_per_V.value, self.deadband_V.value, ratio)

    def vehicle_values(self) -> dict[str, float]:
        """The [thrusters] keys of a vehicle file this fit sets, with their values."""
        out = {"k_N_per_V": self.k_N_per_V.value, "deadband_V": self.deadband_V.value}
        if self.reverse_ratio is not None:
            out["reverse_ratio"] = self.reverse_ratio.value
        return out

    def as_json(self) -> dict:
        """Fitted values named as the vehicle file names them, each {"value", "ci95"}."""
        out = {"k_N_per_V": self.k_N_per_V.as_json(), "deadband_V": self.deadband_V.as_json()}
        if self.reverse_ratio is not None:
            out["reverse_ratio"] = self.reverse_ratio.as_json()
        return out


def _profile_start(volts: np.ndarray, thrust: np.ndarray, reverse: bool) -> tuple[float, float, float, np.ndarray]:
    """Best (k, deadband, ratio, fitted thrust) over a deadband grid, each by linear least squares.

    For a fixed deadband the forward column (multiplying k) and the reverse column (k*ratio)
    have disjoint support, so each coefficient is its own one-column regression and the whole
    grid is solved at once.
    """
    v_max = float(np.max(np.abs(volts)))
    grid = np.linspace(0.0, v_max, _GRID_POINTS, endpoint=False)
    excess = np.maximum(np.abs(volts)[None, :] - grid[:, None], 0.0)  # (grid, points)
    fwd = np.where(volts > 0, excess, 0.0)
    rev = np.where(volts < 0, -excess, 0.0)
    s_ff, s_ft = np.sum(fwd * fwd, axis=1), fwd @ thrust
    s_rr, s_rt = np.sum(rev * rev, axis=1), rev @ thrust
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(s_ff > 0, s_ft / s_ff, 0.0)
        kr = np.where(s_rr > 0, s_rt / s_rr, 0.0) if reverse else np.zeros_like(k)
    rss = float(thrust @ thrust) - k * s_ft - kr * s_rt
    # At least two forward points above the deadband, else k is not determined. The reverse
    # side is not constrained here: reverse data all inside the deadband must be reported as
    # such, not pull the deadband down until some reverse points are active.
    rss = np.where(np.count_nonzero(fwd, axis=1) >= 2, rss, np.inf)
    if not np.any(np.isfinite(rss)):
        return (float("nan"), float("nan"), float("nan"), np.zeros_like(thrust))
    i = int(np.argmin(rss))
    fitted = k[i] * fwd[i] + kr[i] * rev[i]
    ratio = float(kr[i] / k[i]) if reverse and k[i] != 0 else 1.0
    return float(k[i]), float(grid[i]), ratio, fitted


def _check_signal(where: str, n: int, thrust: np.ndarray, fitted: np.ndarray) -> None:
    """Refuse a fit whose largest thrust the noise alone could explain."""
    rms = float(np.sqrt(np.mean((thrust - fitted) ** 2)))
    peak = float(np.max(np.abs(fitted)))
    if peak <= _SIGNAL_TO_NOISE_MIN * rms:
        raise UserError(
            f"{where}: all {n} points look inside the deadband (largest fitted thrust {peak:.3g} N"
            f" against {rms:.3g} N rms noise), nothing to fit"
        )


def _check_reverse_points(where: str, volts: np.ndarray, deadband: float) -> None:
    count = int(np.count_nonzero(volts < -deadband))
    if count < 2:
        raise UserError(
            f"{where}: {count} reverse point(s) beyond the {deadband:.3g} V deadband,"
            " need at least 2 to fit the reverse ratio"
        )


def fit_thrust(voltage_V, thrust_N, where: str = "bench data") -> ThrustFit:
    """Fit k, deadband (and reverse ratio when V < 0 occurs) with 95% intervals.

    Raises UserError (one line, prefixed by `where`) when the data cannot determine the law.
    """
    volts = np.asarray(voltage_V, dtype=float)
    thrust = np.asarray(thrust_N, dtype=float)
    n = volts.size
    reverse = bool(np.any(volts < 0))
    n_params = 3 if reverse else 2
    names = "k, deadband and reverse ratio" if reverse else "k and deadband"
    if n < n_params + 2:
        raise UserError(f"{where}: {n} points, need at least {n_params + 2} to fit {names} with intervals")
    if not np.any(volts > 0):
        raise UserError(f"{where}: no positive voltages; the forward thrust law needs points above the deadband")
    if np.all(thrust == 0.0):
        raise UserError(f"{where}: all {n} points are inside the deadband (no thrust measured), nothing to fit")

    k0, v00, r0, start_fit = _profile_start(volts, thrust, reverse)
    if not math.isfinite(k0):
        raise UserError(f"{where}: too few points away from zero volts to fit {names}")
    # Noise first: a slope the noise alone could make says nothing about k or its sign.
    _check_signal(where, n, thrust, start_fit)
    if k0 <= 0:
        raise UserError(f"{where}: thrust does not rise with voltage (fitted k {k0:.3g} N/V); check the column order")
    if reverse:
        _check_reverse_points(where, volts, v00)
        if r0 <= 0:
            raise UserError(
                f"{where}: thrust at negative voltages is not negative; give reverse thrust as negative numbers"
                " (its sign follows the voltage)"
            )

    v_max = float(np.max(np.abs(volts)))

    def residual(p: np.ndarray) -> np.ndarray:
        ratio = p[2] if reverse else 1.0
        return thrust_law_N(volts, p[0], p[1], ratio) - thrust

    def jacobian(p: np.ndarray) -> np.ndarray:
        k, deadband = p[0], p[1]
        ratio = p[2] if reverse else 1.0
        excess = np.maximum(np.abs(volts) - deadband, 0.0)
        active = np.abs(volts) > deadband
        sign_fac = np.where(volts < 0, -ratio, 1.0)
        cols = [sign_fac * excess, -k * sign_fac * active]
        if reverse:
            cols.append(np.where(volts < 0, -k * excess, 0.0))
        return np.column_stack(cols)

    lower = np.zeros(n_params)
    upper = np.array([np.inf, v_max] + ([np.inf] if reverse else []))
    start = np.array([k0, v00] + ([r0] if reverse else []))
    # least_squares wants a start inside the box; the grid may put the deadband on 0.
    start = np.clip(start, lower + 1e-12, np.where(np.isfinite(upper), upper * (1 - 1e-9), np.inf))
    sol = least_squares(residual, start, jac=jacobian, bounds=(lower, upper), method="trf", x_scale="jac")
    params = sol.x
    resid = residual(params)
    rms = float(np.sqrt(np.mean(resid**2)))

    deadband = float(params[1])
    above = int(np.count_nonzero(volts > deadband))
    if above < 2:
        raise UserError(f"{where}: {above} point(s) above the {deadband:.3g} V deadband, need at least 2 to fit k")
    _check_signal(where, n, thrust, thrust + resid)
    if reverse:
        _check_reverse_points(where, volts, deadband)
    jac = jacobian(params)
    if np.linalg.matrix_rank(jac) < n_params:
        raise UserError(f"{where}: the voltages do not determine {names} (too few distinct voltages)")
    est = estimates_from_jacobian(params, jac, resid, lower=lower)
    return ThrustFit(
        k_N_per_V=est[0],
        deadband_V=est[1],
        reverse_ratio=est[2] if reverse else None,
        n_points=n,
        n_above_deadband=above + int(np.count_nonzero(volts < -deadband)),
        rms_residual_N=rms,
    )


def fit_thrust_by_thruster(voltage_V, thrust_N, thruster: list[str], where: str = "bench data") -> dict[str, ThrustFit]:
    """One fit per thruster name, in the order the names first appear."""
    volts = np.asarray(voltage_V, dtype=float)
    thrust = np.asarray(thrust_N, dtype=float)
    names = np.asarray(thruster, dtype=object)
    out: dict[str, ThrustFit] = {}
    for name in dict.fromkeys(thruster):
        if not name:
            raise UserError(f"{where}: a row has an empty 'thruster' cell")
        mask = names == name
        out[name] = fit_thrust(volts[mask], thrust[mask], where=f"{where}, thruster {name}")
    return out
