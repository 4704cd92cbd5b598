"""Added mass from geometry (paper Section 4.1, eq. 13 and Table 2) and the half-inertia rule (Table 3).

Eq. 13 of the seed paper survives the PDF extraction only as
    "2 2 i i ii i i (a )(b ) 4 M 3 (a b )"
with its Greek letters and operators lost (as they are in its eq. 9). Read as
    M_ii = (4/3) rho pi a_i^2 b_i^2 / (a_i + b_i),
with a_i, b_i the semi-dimensions of the projected area normal to axis i, it reduces for
a_i = b_i = r to (2/3) rho pi r^3, the exact added mass of a sphere, which is the check that
fixes both the reading and the halving. The paper applies it per component (pipes, floats,
thrusters) and sums; it lists no component sizes, so Table 2 cannot be reproduced from the
file's principal dimensions. This module therefore offers three figures side by side:
  - eq. 13 on the envelope of the whole vehicle (a solid block: an upper bound for an open frame);
  - eq. 13 summed over components the user lists (the paper's procedure);
  - Lamb's added mass of the ellipsoid with the envelope's proportions and the vehicle's
    displaced volume (a standard estimate, Newman "Marine Hydrodynamics" 4.13).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from scipy.integrate import quad

from rov_hil.errors import UserError
from rov_hil.model.vehicle import Vehicle

TRANSLATIONAL_AXES = ("surge", "sway", "heave")
# A components table's numeric columns and their range (a part of a small ROV, in metres),
# and the most parts of one kind it may count.
COMPONENT_COLUMNS = {"a_m": (0.0, 100.0), "b_m": (0.0, 100.0)}
MAX_COMPONENT_COUNT = 1000
ADDED_MASS_KEYS = ("X_udot_kg", "Y_vdot_kg", "Z_wdot_kg", "K_pdot_kg_m2", "M_qdot_kg_m2", "N_rdot_kg_m2")


def eq13_added_mass_kg(a_m: float, b_m: float, rho_kg_m3: float) -> float:
    """Paper eq. 13 for one projected area of principal dimensions a, b [m] (full lengths)."""
    if a_m <= 0 or b_m <= 0:
        raise ValueError(f"principal dimensions must be positive, got {a_m}, {b_m}")
    a, b = a_m / 2.0, b_m / 2.0
    return 4.0 / 3.0 * rho_kg_m3 * math.pi * a * a * b * b / (a + b)


def envelope_dimensions(vehicle: Vehicle) -> dict[str, tuple[float, float]]:
    """Principal dimensions of the projected area normal to each translational axis [m]."""
    length, width, height = vehicle.length_m, vehicle.overall_width_m, vehicle.height_with_floats_m
    return {"surge": (height, width), "sway": (height, length), "heave": (width, length)}


def lamb_coefficients(a: float, b: float, c: float) -> tuple[float, float, float]:
    """Lamb's alpha0, beta0, gamma0 of an ellipsoid with semi-axes a, b, c (they sum to 2)."""

    def integral(s: float) -> float:
        def f(lam: float) -> float:
            return 1.0 / ((s * s + lam) * math.sqrt((a * a + lam) * (b * b + lam) * (c * c + lam)))

        return a * b * c * quad(f, 0.0, math.inf)[0]

    return integral(a), integral(b), integral(c)


def ellipsoid_added_mass_kg(vehicle: Vehicle) -> tuple[float, float, float]:
    """Surge, sway, heave added mass of the equal-volume ellipsoid of the envelope's proportions."""
    semi = (vehicle.length_m / 2, vehicle.overall_width_m / 2, vehicle.height_with_floats_m / 2)
    envelope_volume = 4.0 / 3.0 * math.pi * semi[0] * semi[1] * semi[2]
    scale = (vehicle.displaced_volume_m3 / envelope_volume) ** (1.0 / 3.0)
    a, b, c = (s * scale for s in semi)
    mass_of_water = vehicle.rho_kg_m3 * vehicle.displaced_volume_m3
    return tuple(alpha / (2.0 - alpha) * mass_of_water for alpha in lamb_coefficients(a, b, c))


def half_inertia_rule(inertia_kg_m2: tuple[float, float, float]) -> tuple[float, float, float]:
    """Added moments of inertia K_pdot, M_qdot, N_rdot as half of Ix, Iy, Iz (paper Table 3)."""
    return tuple(0.5 * i for i in inertia_kg_m2)


@dataclass(frozen=True)
class Component:
    """One component's projected area normal to an axis: principal dimensions [m], how many."""

    name: str
    axis: str
    a_m: float
    b_m: float
    count: int = 1


def components_added_mass_kg(components: list[Component], rho_kg_m3: float) -> dict[str, float]:
    """Eq. 13 per component, summed per axis (the paper's procedure); only axes listed appear."""
    out: dict[str, float] = {}
    for comp in components:
        if comp.axis not in TRANSLATIONAL_AXES:
            raise UserError(
                f"component {comp.name!r}: axis must be one of {', '.join(TRANSLATIONAL_AXES)}, got {comp.axis!r}"
            )
        if comp.a_m <= 0 or comp.b_m <= 0 or comp.count < 1:
            raise UserError(f"component {comp.name!r}: dimensions must be positive and count at least 1")
        out[comp.axis] = out.get(comp.axis, 0.0) + comp.count * eq13_added_mass_kg(comp.a_m, comp.b_m, rho_kg_m3)
    return out


@dataclass(frozen=True)
class AddedMassEstimate:
    """Geometric added-mass estimates beside the vehicle file's values (SI, positive magnitudes)."""

    eq13_envelope_kg: tuple[float, float, float]
    ellipsoid_kg: tuple[float, float, float]
    components_kg: dict[str, float]
    half_inertia_kg_m2: tuple[float, float, float]
    file_values: tuple[float, float, float, float, float, float]

    def as_json(self) -> dict:
        """Estimates keyed by the vehicle file's [added_mass] names."""
        out = {}
        for i, axis in enumerate(TRANSLATIONAL_AXES):
            key = ADDED_MASS_KEYS[i]
            out[key] = {
                "eq13_envelope": self.eq13_envelope_kg[i],
                "ellipsoid": self.ellipsoid_kg[i],
                "file": self.file_values[i],
            }
            if axis in self.components_kg:
                out[key]["eq13_components"] = self.components_kg[axis]
        for i in range(3):
            out[ADDED_MASS_KEYS[3 + i]] = {"half_inertia": self.half_inertia_kg_m2[i], "file": self.file_values[3 + i]}
        return out


def estimate_added_mass(vehicle: Vehicle, components: list[Component] | None = None) -> AddedMassEstimate:
    """All geometric estimates for a vehicle (components optional) beside its file's values."""
    dims = envelope_dimensions(vehicle)
    envelope = tuple(eq13_added_mass_kg(*sorted(dims[axis]), vehicle.rho_kg_m3) for axis in TRANSLATIONAL_AXES)
    return AddedMassEstimate(
        eq13_envelope_kg=envelope,
        ellipsoid_kg=ellipsoid_added_mass_kg(vehicle),
        components_kg=components_added_mass_kg(components or [], vehicle.rho_kg_m3),
        half_inertia_kg_m2=half_inertia_rule(vehicle.inertia_kg_m2),
        file_values=tuple(vehicle.added_mass),
    )
