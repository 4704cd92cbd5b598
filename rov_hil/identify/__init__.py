"""Vehicle coefficients from bench and tank tests, as the seed paper gets them (Section 4).

Pure functions: data in, fit records out; may import rov_hil.core and rov_hil.model (the vehicle
file). The `hil identify` and `hil estimate` commands (rov_hil.cli.identify,
rov_hil.cli.estimate) are a thin layer over these. Main names: thrust.fit_thrust,
drag.fit_drag, added_mass.estimate_added_mass.
"""

from rov_hil.identify.added_mass import AddedMassEstimate, eq13_added_mass_kg, estimate_added_mass, half_inertia_rule
from rov_hil.identify.drag import DRAG_AXES, DragAxisFit, drag_coefficient, fit_drag, fit_drag_axis, reference_geometry
from rov_hil.identify.stats import Estimate
from rov_hil.identify.thrust import ThrustFit, fit_thrust, fit_thrust_by_thruster

__all__ = [
    "DRAG_AXES",
    "AddedMassEstimate",
    "DragAxisFit",
    "Estimate",
    "ThrustFit",
    "drag_coefficient",
    "eq13_added_mass_kg",
    "estimate_added_mass",
    "fit_drag",
    "fit_drag_axis",
    "fit_thrust",
    "fit_thrust_by_thruster",
    "half_inertia_rule",
    "reference_geometry",
]
