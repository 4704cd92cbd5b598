"""Vehicle files: the TOML format, its validation, and the typed Vehicle record.

The format is the one of rov_hil/vehicles/amc_rov_iv.toml, plus an optional [effects.NAME]
table per physical effect of the effect library (see rov_hil.model.effects). Every error names
the key and the file in one line, because a student editing a vehicle file by hand needs to
know exactly which line to fix.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from rov_hil.core.numbers import finite_float, shown
from rov_hil.core.wear import RelayBudget
from rov_hil.errors import UserError
from rov_hil.model.effects import EFFECT_PARAMETERS, Effects, effects_from_tables


class VehicleFileError(UserError, ValueError):
    """A vehicle file that cannot be used; the message is one line naming key and file."""


DOF_NAMES = ("surge", "sway", "heave", "roll", "pitch", "yaw")


@dataclass(frozen=True)
class Thruster:
    name: str
    position_m: tuple[float, float, float]
    direction: tuple[float, float, float]


@dataclass(frozen=True)
class Vehicle:
    """All parameters of one vehicle, in SI units, body frame x fwd / y stbd / z down."""

    name: str
    source: str
    length_m: float
    frame_width_m: float
    overall_width_m: float
    height_with_floats_m: float
    rho_kg_m3: float
    g_m_s2: float
    mass_kg: float
    inertia_kg_m2: tuple[float, float, float]
    displaced_volume_m3: float
    buoyancy_N: float
    cg_m: tuple[float, float, float]
    cb_m: tuple[float, float, float]
    added_mass: tuple[float, float, float, float, float, float]
    damping_linear: tuple[float, float, float, float, float, float]
    damping_quadratic: tuple[float, float, float, float, float, float]
    supply_V: float
    k_N_per_V: float
    deadband_V: float
    reverse_ratio: float
    thrusters: tuple[Thruster, ...]
    relay_levels: tuple[int, ...]
    switch_delay_s: float
    min_dwell_s: float
    effects: Effects = field(default_factory=Effects)
    relay_budget: RelayBudget = field(default_factory=RelayBudget)

    @property
    def weight_N(self) -> float:
        return self.mass_kg * self.g_m_s2

    @property
    def thruster_names(self) -> tuple[str, ...]:
        return tuple(t.name for t in self.thrusters)


@dataclass(frozen=True)
class Range:
    """Where a vehicle-file number must lie, lo and hi included: a physical range for a small
    to a large ROV, so that a typo (1e308 kg, 1e-300 kg, a negative inertia) is one line here,
    not a NaN twenty steps into a flight."""

    lo: float
    hi: float

    def problem(self, v: float) -> str | None:
        if self.lo > 0 >= v:
            return "must be positive"
        if self.lo == 0 > v:
            return "must not be negative"
        if v < self.lo:
            return f"must be at least {self.lo:g}"
        if v > self.hi:
            return f"must be at most {self.hi:g}"
        return None


SIZE_M = Range(0.001, 50.0)
OFFSET_M = Range(-50.0, 50.0)
INERTIA_KG_M2 = Range(1e-6, 1e5)
COEFFICIENT = Range(0.0, 1e6)  # added mass and damping, kg (kg m^2) and N/(m/s) (N m/(rad/s)) to their squares

# Schema: section -> key -> expected kind: a Range (a number in it), ("vec3", Range), or a word.
_SCHEMA: dict[str, dict[str, object]] = {
    "vehicle": {
        "name": "str",
        "length_m": SIZE_M,
        "frame_width_m": SIZE_M,
        "overall_width_m": SIZE_M,
        "height_with_floats_m": SIZE_M,
    },
    "environment": {"rho_kg_m3": Range(100.0, 2000.0), "g_m_s2": Range(0.1, 30.0)},
    "rigid_body": {
        "mass_kg": Range(0.01, 1e5),
        "Ix_kg_m2": INERTIA_KG_M2,
        "Iy_kg_m2": INERTIA_KG_M2,
        "Iz_kg_m2": INERTIA_KG_M2,
        "displaced_volume_m3": Range(1e-6, 100.0),
        "buoyancy_N": Range(1e-3, 1e6),
        "cg_m": ("vec3", OFFSET_M),
        "cb_m": ("vec3", OFFSET_M),
    },
    "added_mass": dict.fromkeys(
        ("X_udot_kg", "Y_vdot_kg", "Z_wdot_kg", "K_pdot_kg_m2", "M_qdot_kg_m2", "N_rdot_kg_m2"), COEFFICIENT),
    "damping.linear": dict.fromkeys(("Xu", "Yv", "Zw", "Kp", "Mq", "Nr"), COEFFICIENT),
    "damping.quadratic": dict.fromkeys(("Xuu", "Yvv", "Zww", "Kpp", "Mqq", "Nrr"), COEFFICIENT),
    "thrusters": {
        "supply_V": Range(0.1, 1000.0),
        "k_N_per_V": Range(1e-6, 1000.0),
        "deadband_V": Range(0.0, 1000.0),
        "reverse_ratio": Range(0.01, 2.0),
        "unit": "units",
    },
    "relays": {"levels": "levels", "switch_delay_s": Range(0.0, 10.0), "min_dwell_s": Range(0.0, 60.0)},
}
_UNIT_SCHEMA = {"name": "str", "position_m": ("vec3", OFFSET_M), "direction": ("vec3", Range(-1.0, 1.0))}
_OPTIONAL_SECTIONS = {"effects"}


def default_vehicle_path() -> Path:
    """Path of the packaged AMC ROV-IV vehicle file."""
    return Path(str(resources.files("rov_hil") / "vehicles" / "amc_rov_iv.toml"))


def load_vehicle(path: str | Path | None = None) -> Vehicle:
    """Load and validate a vehicle file (the packaged AMC ROV-IV when path is None)."""
    path = Path(path) if path is not None else default_vehicle_path()
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise VehicleFileError(f"{path}: no such vehicle file") from None
    except OSError as exc:
        raise VehicleFileError(f"{path}: cannot read vehicle file ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise VehicleFileError(f"{path}: not a vehicle file (not UTF-8 text)") from None
    try:
        data = tomllib.loads(text)
    except ValueError as exc:  # TOMLDecodeError, or an integer too long to read
        raise VehicleFileError(f"{path}: not valid TOML ({exc})") from None
    return vehicle_from_dict(data, source=str(path))


def _suggest(key: str, known: list[str]) -> str:
    close = difflib.get_close_matches(key, known, n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _check_value(value: Any, kind: object, where: str) -> Any:
    if kind == "str":
        if not isinstance(value, str):
            raise VehicleFileError(f"{where} must be a string, got {type(value).__name__}")
        return value
    if isinstance(kind, Range):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise VehicleFileError(f"{where} must be a number, got {type(value).__name__}")
        number = finite_float(value)
        if number is None:
            raise VehicleFileError(f"{where} must be finite, got {shown(value)}")
        problem = kind.problem(number)
        if problem is not None:
            raise VehicleFileError(f"{where} {problem}, got {shown(value)}")
        return number
    if isinstance(kind, tuple) and kind[0] == "vec3":
        if not isinstance(value, list) or len(value) != 3:
            raise VehicleFileError(f"{where} must be a list of 3 numbers")
        return tuple(_check_value(v, kind[1], where) for v in value)
    if kind == "levels":
        if not isinstance(value, list) or not value or not all(
            isinstance(v, int) and not isinstance(v, bool) and v in (-1, 0, 1) for v in value
        ):
            raise VehicleFileError(f"{where} must be a list drawn from -1, 0, 1")
        return tuple(value)
    raise AssertionError(kind)


def _section(data: dict, dotted: str) -> Any:
    node: Any = data
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def vehicle_from_dict(data: dict, source: str = "<dict>") -> Vehicle:
    """Validate a parsed vehicle file and build the Vehicle; errors name key and file."""

    def fail(msg: str) -> VehicleFileError:
        return VehicleFileError(f"{source}: {msg}")

    top_known = {s.split(".")[0] for s in _SCHEMA} | _OPTIONAL_SECTIONS
    for key in data:
        if key not in top_known:
            raise fail(f"unknown section [{key}]{_suggest(key, sorted(top_known))}")
    values: dict[str, dict[str, Any]] = {}
    for section, keys in _SCHEMA.items():
        table = _section(data, section)
        if table is None:
            raise fail(f"missing section [{section}]")
        if not isinstance(table, dict):
            raise fail(f"[{section}] must be a table")
        allowed = set(keys) | ({"budget"} if section == "relays" else set())
        for key in table:
            if key not in allowed:
                raise fail(f"unknown key '{key}' in [{section}]{_suggest(key, sorted(allowed))}")
        got: dict[str, Any] = {}
        for key, kind in keys.items():
            if key not in table:
                raise fail(f"missing key '{key}' in [{section}]")
            where = f"key '{key}' in [{section}]"
            if kind == "units":
                got[key] = _check_units(table[key], fail)
            else:
                try:
                    got[key] = _check_value(table[key], kind, where)
                except VehicleFileError as exc:
                    raise fail(str(exc)) from None
        values[section] = got
    damping = data.get("damping", {})
    for key in damping:
        if key not in ("linear", "quadratic"):
            raise fail(f"unknown key '{key}' in [damping]{_suggest(key, ['linear', 'quadratic'])}")

    rb = values["rigid_body"]
    env = values["environment"]
    inertia = np.diag([rb["Ix_kg_m2"], rb["Iy_kg_m2"], rb["Iz_kg_m2"]])
    mass_matrix = np.diag(
        [rb["mass_kg"]] * 3 + [rb["Ix_kg_m2"], rb["Iy_kg_m2"], rb["Iz_kg_m2"]]
    ) + np.diag(list(values["added_mass"].values()))
    if np.any(np.linalg.eigvalsh(inertia) <= 0) or np.any(np.linalg.eigvalsh(mass_matrix) <= 0):
        raise fail("key 'Ix_kg_m2' in [rigid_body]: inertia matrix is not positive definite")
    # Principal moments must satisfy the triangle inequality to be a physical rigid body.
    ix, iy, iz = rb["Ix_kg_m2"], rb["Iy_kg_m2"], rb["Iz_kg_m2"]
    for name, a, b, c in (("Ix_kg_m2", ix, iy, iz), ("Iy_kg_m2", iy, iz, ix), ("Iz_kg_m2", iz, ix, iy)):
        if a > b + c:
            raise fail(
                f"key '{name}' in [rigid_body]: {a} exceeds the sum of the other two moments,"
                " so the inertia tensor is not physical"
            )
    th = values["thrusters"]
    if th["deadband_V"] >= th["supply_V"]:
        raise fail(f"key 'deadband_V' in [thrusters] must be in [0, supply_V), got {th['deadband_V']}")
    rel = values["relays"]

    budget = _relay_budget(data["relays"].get("budget"), fail)

    try:
        effects = effects_from_tables(data.get("effects", {}))
    except ValueError as exc:
        raise fail(str(exc)) from None

    v = values["vehicle"]
    am = values["added_mass"]
    lin = values["damping.linear"]
    quad = values["damping.quadratic"]
    return Vehicle(
        name=v["name"],
        source=source,
        length_m=v["length_m"],
        frame_width_m=v["frame_width_m"],
        overall_width_m=v["overall_width_m"],
        height_with_floats_m=v["height_with_floats_m"],
        rho_kg_m3=env["rho_kg_m3"],
        g_m_s2=env["g_m_s2"],
        mass_kg=rb["mass_kg"],
        inertia_kg_m2=(ix, iy, iz),
        displaced_volume_m3=rb["displaced_volume_m3"],
        buoyancy_N=rb["buoyancy_N"],
        cg_m=rb["cg_m"],
        cb_m=rb["cb_m"],
        added_mass=tuple(am.values()),
        damping_linear=tuple(lin.values()),
        damping_quadratic=tuple(quad.values()),
        supply_V=th["supply_V"],
        k_N_per_V=th["k_N_per_V"],
        deadband_V=th["deadband_V"],
        reverse_ratio=th["reverse_ratio"],
        thrusters=th["unit"],
        relay_levels=rel["levels"],
        switch_delay_s=rel["switch_delay_s"],
        min_dwell_s=rel["min_dwell_s"],
        effects=effects,
        relay_budget=budget,
    )


# [relays.budget]: every key optional (the defaults are RelayBudget's).
_BUDGET_KEYS = {"enable_rated_ops": Range(1.0, 1e12), "reverse_rated_ops": Range(1.0, 1e12),
                "target_life_h": Range(1e-3, 1e6), "priority": "str"}
BUDGET_PRIORITIES = ("wear", "tracking")


def _relay_budget(table: Any, fail) -> RelayBudget:
    """The switching budget: each relay's rated operations and the flight hours they must last."""
    if table is None:
        return RelayBudget()
    if not isinstance(table, dict):
        raise fail("[relays.budget] must be a table")
    got: dict[str, Any] = {}
    for key, value in table.items():
        if key not in _BUDGET_KEYS:
            raise fail(f"unknown key '{key}' in [relays.budget]{_suggest(key, sorted(_BUDGET_KEYS))}")
        try:
            got[key] = _check_value(value, _BUDGET_KEYS[key], f"key '{key}' in [relays.budget]")
        except VehicleFileError as exc:
            raise fail(str(exc)) from None
    if "priority" in got and got["priority"] not in BUDGET_PRIORITIES:
        raise fail(f"key 'priority' in [relays.budget] must be 'wear' or 'tracking', got {got['priority']!r}")
    return RelayBudget(**got)


def _check_units(units: Any, fail) -> tuple[Thruster, ...]:
    if not isinstance(units, list) or not units:
        raise fail("[[thrusters.unit]] must list at least one thruster")
    out = []
    for i, unit in enumerate(units):
        where = f"[[thrusters.unit]] #{i + 1}"
        if not isinstance(unit, dict):
            raise fail(f"{where} must be a table")
        for key in unit:
            if key not in _UNIT_SCHEMA:
                raise fail(f"unknown key '{key}' in {where}{_suggest(key, sorted(_UNIT_SCHEMA))}")
        got = {}
        for key, kind in _UNIT_SCHEMA.items():
            if key not in unit:
                raise fail(f"missing key '{key}' in {where}")
            try:
                got[key] = _check_value(unit[key], kind, f"key '{key}' in {where}")
            except VehicleFileError as exc:
                raise fail(str(exc)) from None
        norm = math.sqrt(sum(c * c for c in got["direction"]))
        if abs(norm - 1.0) > 1e-6:
            raise fail(f"key 'direction' in {where} must be a unit vector, has length {norm:.4g}")
        out.append(Thruster(got["name"], got["position_m"], got["direction"]))
    names = [t.name for t in out]
    if len(set(names)) != len(names):
        raise fail("[[thrusters.unit]] names must be unique")
    return tuple(out)


__all__ = [
    "BUDGET_PRIORITIES",
    "DOF_NAMES",
    "EFFECT_PARAMETERS",
    "RelayBudget",
    "Thruster",
    "Vehicle",
    "VehicleFileError",
    "default_vehicle_path",
    "load_vehicle",
    "vehicle_from_dict",
]
