"""Thrust-bench fit: the model's thrust law from thrust measured against supply voltage.

The law is the one of hil.model.thrusters (paper Section 4.3, Fig. 16):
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

from hil.errors import UserError
from hil.identify.stats import Estimate, estimates_from_jacobian

# A fitted thrust below this many residual standard deviations is indistinguishable from the
# load cell's noise: the data then say nothing about k (all points inside the deadband).
_SIGNAL_TO_NOISE_MIN = 5.0
_GRID_POINTS = 400


def thrust_law_N(voltage_V, k_N_per_V: float, deadband_V: float, reverse_ratio: float = 1.0) -> np.ndarray:
    """Thrust [N] of the model's law for supply voltages [V] (array in, array out)."""
    volts = np.asarray(voltage_V, dtype=float)
    excess = np.maximum(np.abs(volts) - deadband_V, 0.0)
    return np.where(volts < 0, -reverse_ratio * k_N_per_V * excess, k_N_per_V * excess)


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


def _design(volts: np.ndarray, deadband: float, reverse: bool) -> np.ndarray:
    """Columns multiplying k (forward) and k*ratio (reverse) for a fixed deadband."""
    excess = np.maximum(np.abs(volts) - deadband, 0.0)
    cols = [np.where(volts > 0, excess, 0.0)]
    if reverse:
        cols.append(np.where(volts < 0, -excess, 0.0))
    return np.column_stack(cols)


def _profile_start(volts: np.ndarray, thrust: np.ndarray, reverse: bool) -> tuple[float, float, float]:
    """Best (k, deadband, ratio) over a deadband grid, each solved by linear least squares."""
    v_max = float(np.max(np.abs(volts)))
    best = None
    for deadband in np.linspace(0.0, v_max, _GRID_POINTS, endpoint=False):
        x = _design(volts, deadband, reverse)
        # Keep at least two active points per side, else the column is (nearly) degenerate.
        if np.count_nonzero(x[:, 0]) < 2 or (reverse and np.count_nonzero(x[:, 1]) < 2):
            continue
        coef, *_ = np.linalg.lstsq(x, thrust, rcond=None)
        rss = float(np.sum((thrust - x @ coef) ** 2))
        if best is None or rss < best[0]:
            best = (rss, float(deadband), coef)
    if best is None:
        return (float("nan"), float("nan"), float("nan"))
    _, deadband, coef = best
    k = float(coef[0])
    ratio = float(coef[1]) / k if reverse and k != 0 else 1.0
    return k, deadband, ratio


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

    k0, v00, r0 = _profile_start(volts, thrust, reverse)
    if not math.isfinite(k0):
        raise UserError(f"{where}: too few points away from zero volts to fit {names}")
    if k0 <= 0:
        raise UserError(f"{where}: thrust does not rise with voltage (fitted k {k0:.3g} N/V); check the column order")
    if reverse and r0 <= 0:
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

    k, deadband = float(params[0]), float(params[1])
    above = int(np.count_nonzero(volts > deadband))
    below_rev = int(np.count_nonzero(volts < -deadband))
    fitted_peak = float(np.max(np.abs(thrust_law_N(volts, *params))))
    if above < 2 or fitted_peak <= _SIGNAL_TO_NOISE_MIN * rms:
        raise UserError(
            f"{where}: all {n} points look inside the deadband (largest fitted thrust {fitted_peak:.3g} N"
            f" against {rms:.3g} N rms noise), nothing to fit"
        )
    if reverse and below_rev < 2:
        raise UserError(
            f"{where}: {below_rev} reverse point(s) beyond the {deadband:.3g} V deadband,"
            " need at least 2 to fit the reverse ratio"
        )
    jac = jacobian(params)
    if np.linalg.matrix_rank(jac) < n_params:
        raise UserError(f"{where}: the voltages do not determine {names} (too few distinct voltages)")
    est = estimates_from_jacobian(params, jac, resid, lower=lower)
    return ThrustFit(
        k_N_per_V=est[0],
        deadband_V=est[1],
        reverse_ratio=est[2] if reverse else None,
        n_points=n,
        n_above_deadband=above + below_rev,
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
