"""Tank-test fit: linear and quadratic damping per axis from drag force against flow speed.

The model's damping (docs/MODEL.md) is F = lin*s + quad*s*|s| per axis, both coefficients
positive magnitudes. That is linear in the two coefficients, so each axis is an ordinary
least-squares fit; a coefficient the data would make negative is held at zero (the vehicle
file refuses negative damping) and the other refitted alone.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass

import numpy as np
from scipy.optimize import nnls

from rov_hil.errors import UserError
from rov_hil.identify.stats import Estimate, estimates_from_jacobian
from rov_hil.model.vehicle import Vehicle

# axis -> (vehicle-file key in [damping.linear], key in [damping.quadratic])
DRAG_AXES: dict[str, tuple[str, str]] = {
    "surge": ("Xu", "Xuu"),
    "sway": ("Yv", "Yvv"),
    "heave": ("Zw", "Zww"),
    "roll": ("Kp", "Kpp"),
    "pitch": ("Mq", "Mqq"),
    "yaw": ("Nr", "Nrr"),
}
ROTATIONAL = ("roll", "pitch", "yaw")
# A tank test's columns and the range a reading can have: speed in m/s (rad/s for the
# rotational axes), force in N (N*m); beyond these, a unit or a column mistake.
TANK_COLUMNS = {"speed": (-20.0, 20.0), "force": (-1e5, 1e5)}
# A negative speed is taken as a deliberate two-way test only with at least this many of them;
# fewer among positive speeds is a sign slip in a table of channel speeds (magnitudes).
MIN_REVERSE_POINTS = 3


def axis_units(axis: str) -> tuple[str, str, str]:
    """(speed unit, force unit, linear-coefficient unit) of an axis."""
    if axis in ROTATIONAL:
        return "rad/s", "N*m", "N*m/(rad/s)"
    return "m/s", "N", "N/(m/s)"


@dataclass(frozen=True)
class DragAxisFit:
    """Damping of one axis: F = linear*s + quadratic*s|s| (positive magnitudes, SI)."""

    axis: str
    linear: Estimate
    quadratic: Estimate
    n_points: int
    rms_residual: float
    held_at_zero: tuple[str, ...] = ()

    def force(self, speed) -> np.ndarray:
        """Damping force [N] or moment [N*m] the fit predicts at these speeds."""
        s = np.asarray(speed, dtype=float)
        return self.linear.value * s + self.quadratic.value * s * np.abs(s)

    def vehicle_keys(self) -> tuple[str, str]:
        """The ([damping.linear], [damping.quadratic]) keys of this axis in a vehicle file."""
        return DRAG_AXES[self.axis]

    def as_json(self) -> dict:
        """{"linear": {"value", "ci95"}, "quadratic": {...}}."""
        return {"linear": self.linear.as_json(), "quadratic": self.quadratic.as_json()}


def reference_geometry(vehicle: Vehicle, axis: str) -> tuple[float, float | None]:
    """Reference area [m^2] and, for rotation, arm [m] of the drag coefficient of an axis.

    The choice, from the principal dimensions of the vehicle file (paper Table 1), taking the
    envelope of the frame with its floats:
      surge: frontal area  overall_width x height_with_floats
      sway:  side area     length x height_with_floats
      heave: plan area     length x overall_width
      roll:  plan area, arm overall_width/2 (the frame's sides sweep up and down)
      pitch: plan area, arm length/2        (its ends sweep up and down)
      yaw:   side area, arm length/2        (its ends sweep sideways)
    """
    length, width, height = vehicle.length_m, vehicle.overall_width_m, vehicle.height_with_floats_m
    table = {
        "surge": (width * height, None),
        "sway": (length * height, None),
        "heave": (length * width, None),
        "roll": (length * width, width / 2),
        "pitch": (length * width, length / 2),
        "yaw": (length * height, length / 2),
    }
    return table[axis]


def drag_coefficient(vehicle: Vehicle, axis: str, speed, force) -> np.ndarray:
    """Non-dimensional drag coefficient per point (NaN at zero speed).

    Linear axes: Cd = F / (0.5 rho A U^2). Rotational axes use the tip speed U = omega*R and
    the moment arm R: Cm = M / (0.5 rho A R^3 omega^2). A and R from reference_geometry.
    """
    s = np.asarray(speed, dtype=float)
    f = np.asarray(force, dtype=float)
    area, arm = reference_geometry(vehicle, axis)
    scale = 0.5 * vehicle.rho_kg_m3 * area * (arm**3 if arm is not None else 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        cd = np.abs(f) / (scale * s**2)
    return np.where(s == 0, np.nan, cd)


def quadratic_drag_coefficient(vehicle: Vehicle, fit: DragAxisFit) -> Estimate:
    """The drag coefficient the quadratic term alone gives (the high-speed limit of Cd)."""
    area, arm = reference_geometry(vehicle, fit.axis)
    scale = 0.5 * vehicle.rho_kg_m3 * area * (arm**3 if arm is not None else 1.0)
    q = fit.quadratic
    return Estimate(q.value / scale, q.stderr / scale, (q.ci95[0] / scale, q.ci95[1] / scale))


def normalise_axes(axes: list[str], lines: list[int], where: str) -> list[str]:
    """Lower-case axis names, refusing any that is not one of the six."""
    out = []
    for name, line in zip(axes, lines):
        axis = name.strip().lower()
        if axis not in DRAG_AXES:
            close = difflib.get_close_matches(axis, list(DRAG_AXES), n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise UserError(f"{where} line {line}: unknown axis {name!r}{hint}; axes are {', '.join(DRAG_AXES)}")
        out.append(axis)
    return out


def check_speed_signs(axes: list[str], speeds, lines: list[int], where: str) -> None:
    """Refuse a stray negative speed on an axis whose other speeds are all positive."""
    s = np.asarray(speeds, dtype=float)
    ax = np.asarray(axes, dtype=object)
    for axis in dict.fromkeys(axes):
        mask = ax == axis
        neg = np.flatnonzero(mask & (s < 0))
        n_pos = int(np.count_nonzero(mask & (s > 0)))
        if n_pos and 0 < neg.size < MIN_REVERSE_POINTS:
            i = int(neg[0])
            raise UserError(
                f"{where} line {lines[i]}: negative speed {s[i]:g} on axis {axis}, whose other {n_pos} speeds"
                f" are positive; give speeds as positive magnitudes (or at least {MIN_REVERSE_POINTS}"
                " negative speeds for a two-way test)"
            )


def fit_drag_axis(speed, force, axis: str, where: str = "tank data") -> DragAxisFit:
    """Fit F = lin*s + quad*s|s| for one axis with 95% intervals, holding a negative coefficient at 0."""
    s = np.asarray(speed, dtype=float)
    f = np.asarray(force, dtype=float)
    _, force_unit, _ = axis_units(axis)
    moving = s != 0
    n_distinct = np.unique(np.abs(s[moving])).size
    if s.size < 3 or n_distinct < 2:
        raise UserError(
            f"{where}: axis {axis} has {s.size} points at {n_distinct} non-zero speeds; need at least 3 points"
            " at 2 or more different speeds to fit linear and quadratic damping"
        )
    x = np.column_stack([s, s * np.abs(s)])
    coef, *_ = np.linalg.lstsq(x, f, rcond=None)
    held: tuple[str, ...] = ()
    if np.all(coef >= 0):
        values = coef
        est = estimates_from_jacobian(values, x, f - x @ values, lower=np.zeros(2))
    else:
        values, _ = nnls(x, f)
        free = np.flatnonzero(values > 0)
        if free.size == 0:
            raise UserError(
                f"{where}: on axis {axis} the {force_unit} does not grow with speed; forces must have the sign"
                " of the speed (drag opposing the flow, as a positive number for a positive speed)"
            )
        names = ("linear", "quadratic")
        held = tuple(names[i] for i in range(2) if i not in free)
        # Interval of the free coefficient from the reduced model it was refitted with. The held
        # one runs from 0 to the detection limit t*se of the unconstrained fit: the largest term
        # that could hide in this noise (the unconstrained upper bound is below 0 at times, and
        # an interval [0, 0] would claim a certainty the data do not have).
        reduced = estimates_from_jacobian(values[free], x[:, free], f - x @ values, lower=np.zeros(free.size))
        full = estimates_from_jacobian(coef, x, f - x @ coef)
        est = []
        for i in range(2):
            if i in free:
                est.append(reduced[list(free).index(i)])
            else:
                half_width = (full[i].ci95[1] - full[i].ci95[0]) / 2
                est.append(Estimate(0.0, full[i].stderr, (0.0, half_width)))
    resid = f - x @ np.array([e.value for e in est])
    return DragAxisFit(
        axis=axis,
        linear=est[0],
        quadratic=est[1],
        n_points=int(s.size),
        rms_residual=float(np.sqrt(np.mean(resid**2))),
        held_at_zero=held,
    )


def fit_drag(axes: list[str], speed, force, lines: list[int] | None = None,
             where: str = "tank data") -> dict[str, DragAxisFit]:
    """Fit every axis present, in the order axes first appear; errors name line and axis."""
    lines = list(lines) if lines is not None else list(range(2, len(axes) + 2))
    axes = normalise_axes(list(axes), lines, where)
    check_speed_signs(axes, speed, lines, where)
    s = np.asarray(speed, dtype=float)
    f = np.asarray(force, dtype=float)
    ax = np.asarray(axes, dtype=object)
    if s.size == 0:
        raise UserError(f"{where}: no data rows")
    return {axis: fit_drag_axis(s[ax == axis], f[ax == axis], axis, where) for axis in dict.fromkeys(axes)}
