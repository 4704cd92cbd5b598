"""The emulated board's parameter table, built from the vehicle's parameter table
(rov_hil/core/parameters.toml) for one vehicle: each derived default resolved from the
vehicle file, the autopilot's budget-sized gains, the sensor noise and the --speed.

The board's C++ table and the docs' list are generated from the same rows with the packaged
vehicle (rov_hil.firmware_sim.params_codegen), so the two firmwares cannot drift apart.
"""

from __future__ import annotations

import math

from rov_hil.control.autopilot import AutopilotParams
from rov_hil.core.parameters import TABLE, ParamRow
from rov_hil.firmware_sim.params import ParamSpec
from rov_hil.model import Vehicle
from rov_hil.model.relays import cycle_for_budget
from rov_hil.sim.sensors import EARTH_FIELD_NED_GAUSS, SensorNoise

RELAY_CYCLE_MAX_S = 10.0  # RELAY_CYCLE_S's range ends here; a longer budget cycle is cut to it


def resolve_default(row: ParamRow, vehicle: Vehicle, speed: float = 1.0) -> float:
    """The row's default for this vehicle (a number stays what it is)."""
    d = row.default
    if not isinstance(d, str):
        return d
    if d == "autopilot":
        budget = vehicle.relay_budget
        params = AutopilotParams.for_budget(budget) if budget is not None else AutopilotParams()
        return float(getattr(params, row.field))
    if d == "relay_cycle":
        return min(RELAY_CYCLE_MAX_S, cycle_for_budget(vehicle.relay_budget, vehicle.min_dwell_s))
    if d == "speed":
        return float(speed)
    if d == "field_declination":
        return math.degrees(math.atan2(EARTH_FIELD_NED_GAUSS[1], EARTH_FIELD_NED_GAUSS[0]))
    source, _, field = d.partition(".")
    if source == "vehicle":
        return float(getattr(vehicle, field))
    if source == "noise":
        return float(getattr(SensorNoise(), field))
    if source == "gyro_bias":
        return float(vehicle.effects.get("gyro_bias", field))
    raise ValueError(f"{row.name}: no way to resolve the default {d!r}")


def resolved_spec(row: ParamRow, vehicle: Vehicle, speed: float = 1.0) -> ParamSpec:
    """The row as a ParamSpec of this vehicle (its range widened to its default where allowed)."""
    default = resolve_default(row, vehicle, speed)
    lo, hi = row.lo, row.hi
    if row.widen:
        lo, hi = min(lo, default), max(hi, default)
    return ParamSpec(row.name, default, lo, hi, row.doc, integer=row.integer, read_only=row.read_only,
                     mav_type=row.mav_param_type, unit=row.unit)


def param_specs(vehicle: Vehicle, speed: float, hil_sensors: bool) -> list[ParamSpec]:
    """The emulated firmware's parameters: with the simulated plant ("sim") or fed HIL_SENSOR ("hil")."""
    return [resolved_spec(row, vehicle, speed) for row in TABLE.on("hil" if hil_sensors else "sim")]


# SENS_*_NSE parameter -> the SensorNoise field it sets.
NOISE_FIELDS = {row.name: row.default.partition(".")[2] for row in TABLE.rows
                if isinstance(row.default, str) and row.default.startswith("noise.")}
