"""A fitted value with its 95% interval, and the least-squares covariance it comes from."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats


@dataclass(frozen=True)
class Estimate:
    """A fitted value, its standard error and 95% interval (t-distribution)."""

    value: float
    stderr: float
    ci95: tuple[float, float]

    def contains(self, truth: float) -> bool:
        """True when truth lies inside the 95% interval."""
        return self.ci95[0] <= truth <= self.ci95[1]

    def as_json(self) -> dict:
        """The `{"value": ..., "ci95": [lo, hi]}` form of the --json output."""
        return {"value": self.value, "ci95": [self.ci95[0], self.ci95[1]]}


def estimates_from_jacobian(
    values: np.ndarray,
    jacobian: np.ndarray,
    residuals: np.ndarray,
    lower: np.ndarray | None = None,
) -> list[Estimate]:
    """Estimates from a least-squares solution: cov = s^2 (J^T J)^-1, t quantile on n-p dof.

    `lower` clips each interval at a physical lower bound (a damping coefficient is never
    negative), so an interval never offers values the vehicle file would refuse.
    """
    n, p = jacobian.shape
    dof = n - p
    if dof < 1:
        raise ValueError(f"{n} points for {p} parameters: no degrees of freedom left")
    s2 = float(residuals @ residuals) / dof
    jtj = jacobian.T @ jacobian
    # A singular J^T J means a parameter the data do not determine; callers check for this
    # before fitting, so here it is a programming error rather than a user one.
    cov = s2 * np.linalg.inv(jtj)
    t = float(stats.t.ppf(0.975, dof))
    out = []
    for i, value in enumerate(values):
        se = math.sqrt(max(float(cov[i, i]), 0.0))
        lo, hi = float(value) - t * se, float(value) + t * se
        if lower is not None and math.isfinite(lower[i]):
            lo, hi = max(lo, float(lower[i])), max(hi, float(lower[i]))
        out.append(Estimate(float(value), se, (lo, hi)))
    return out
