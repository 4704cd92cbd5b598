"""The effect library: physical effects a nominal model may miss, by name and parameters.

One library serves both sides of the model-gap workflow: a vehicle file with an
[effects.NAME] table makes flights that carry the effect, and a diagnosis writes its finding
back as the same table. Every parameter has a neutral value at which the effect vanishes.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from rov_hil.core.numbers import finite_float, shown
from rov_hil.model import force_terms

_DOFS = ("surge", "sway", "heave", "roll", "pitch", "yaw")

# effect -> parameter -> neutral value (the value at which the effect does nothing).
EFFECT_PARAMETERS: dict[str, dict[str, float]] = {
    "current": {"north_m_s": 0.0, "east_m_s": 0.0, "down_m_s": 0.0},
    "buoyancy_offset": {"net_buoyancy_N": 0.0},
    "cb_offset": {"x_m": 0.0, "y_m": 0.0},
    "reverse_thrust_ratio": {"ratio": 1.0},
    "thruster_lag": {"time_constant_s": 0.0},
    "thruster_gain": {"port": 1.0, "starboard": 1.0, "vertical": 1.0},
    "damping_scale": {f"{d}_{kind}": 1.0 for d in _DOFS for kind in ("linear", "quadratic")},
    "added_mass_scale": dict.fromkeys(_DOFS, 1.0),
    "gyro_bias": {"p_rad_s": 0.0, "q_rad_s": 0.0, "r_rad_s": 0.0},
    # Drag of the deployed tether: a horizontal force against the vehicle's motion through
    # the water, F = -c * L * |v_h| v_h, with L the straight-line tether length from the
    # anchor (on the surface at the tracker origin unless moved). It grows as the vehicle
    # goes further out, which is what tells it apart from the vehicle's own damping.
    "tether_drag": {"coefficient_N_s2_m3": 0.0, "anchor_north_m": 0.0, "anchor_east_m": 0.0},
}

# Plausible ranges, used to refuse nonsense in vehicle files and to bound fits.
EFFECT_BOUNDS: dict[str, dict[str, tuple[float, float]]] = {
    "current": dict.fromkeys(EFFECT_PARAMETERS["current"], (-2.0, 2.0)),
    "buoyancy_offset": {"net_buoyancy_N": (-20.0, 20.0)},
    "cb_offset": {"x_m": (-0.2, 0.2), "y_m": (-0.2, 0.2)},
    "reverse_thrust_ratio": {"ratio": (0.05, 2.0)},
    "thruster_lag": {"time_constant_s": (0.0, 5.0)},
    "thruster_gain": dict.fromkeys(EFFECT_PARAMETERS["thruster_gain"], (0.0, 3.0)),
    "damping_scale": dict.fromkeys(EFFECT_PARAMETERS["damping_scale"], (0.0, 20.0)),
    "added_mass_scale": dict.fromkeys(EFFECT_PARAMETERS["added_mass_scale"], (0.0, 20.0)),
    "gyro_bias": dict.fromkeys(EFFECT_PARAMETERS["gyro_bias"], (-1.0, 1.0)),
    "tether_drag": {
        "coefficient_N_s2_m3": (0.0, 100.0),
        "anchor_north_m": (-1000.0, 1000.0),
        "anchor_east_m": (-1000.0, 1000.0),
    },
}


# The generic effect a diagnosis writes when no named effect explains a flight: a force per
# degree of freedom as a sum of named terms (rov_hil.model.force_terms). Not a library effect: it
# has no fixed parameters, its keys are 'dof.term' (a [effects.extra_force.DOF] table each).
EXTRA_FORCE = "extra_force"


@dataclass(frozen=True)
class Effects:
    """The effects a vehicle carries: effect name -> parameter -> value (others neutral)."""

    values: Mapping[str, Mapping[str, float]] = field(default_factory=dict)

    def get(self, effect: str, parameter: str) -> float:
        """The parameter's value, or its neutral value when the effect is absent."""
        if effect == EXTRA_FORCE:
            if not force_terms.is_setting(parameter):
                force_terms.parse_key(parameter)
            return float(self.values.get(effect, {}).get(parameter, 0.0))
        neutral = EFFECT_PARAMETERS[effect][parameter]
        return float(self.values.get(effect, {}).get(parameter, neutral))

    def active(self) -> tuple[str, ...]:
        """Names of effects with at least one non-neutral parameter."""
        return tuple(
            name
            for name, params in self.values.items()
            if (any(v != 0 for v in params.values()) if name == EXTRA_FORCE
                else any(params.get(k, n) != n for k, n in EFFECT_PARAMETERS[name].items()))
        )

    def extra_force_matrix(self):
        """(6, number of terms) coefficients of [effects.extra_force] (zeros without one)."""
        return force_terms.coefficient_matrix(dict(self.values.get(EXTRA_FORCE, {})))

    def with_effect(self, effect: str, parameters: Mapping[str, float]) -> Effects:
        """A copy with one effect's parameters set (merged over any it had)."""
        check_effect(effect, parameters)
        merged = {k: dict(v) for k, v in self.values.items()}
        merged.setdefault(effect, {}).update({k: float(v) for k, v in parameters.items()})
        return Effects(merged)


def check_effect(effect: str, parameters: Mapping[str, object]) -> None:
    """Raise ValueError (one line) unless the effect and its parameters are known and sane."""
    if effect == EXTRA_FORCE:
        for key, value in parameters.items():
            if force_terms.is_setting(key):
                force_terms.check_setting(key, value)
                continue
            force_terms.parse_key(key)
            where = f"term '{key.partition('.')[2]}' in [effects.extra_force.{key.partition('.')[0]}]"
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"{where} must be a number")
            number = finite_float(value)
            if number is None or abs(number) > force_terms.COEFFICIENT_BOUND:
                raise ValueError(f"{where} must be finite and within +-{force_terms.COEFFICIENT_BOUND:g}, "
                                 f"got {shown(value)}")
        swell = [key.partition(".") for key in parameters if key.endswith((".swell_sin", ".swell_cos"))]
        if swell and force_terms.swell_settings(parameters) is None:
            dof, _, term = swell[0]
            raise ValueError(f"term '{term}' in [effects.extra_force.{dof}] needs [effects.extra_force.swell] "
                             "with period_s and decay_m")
        return
    if effect not in EFFECT_PARAMETERS:
        import difflib

        close = difflib.get_close_matches(effect, list(EFFECT_PARAMETERS), n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise ValueError(f"unknown effect [effects.{effect}]{hint}")
    known = EFFECT_PARAMETERS[effect]
    for key, value in parameters.items():
        if key not in known:
            import difflib

            close = difflib.get_close_matches(key, list(known), n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise ValueError(f"unknown key '{key}' in [effects.{effect}]{hint}")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"key '{key}' in [effects.{effect}] must be a number")
        number = finite_float(value)
        if number is None:
            raise ValueError(f"key '{key}' in [effects.{effect}] must be finite, got {shown(value)}")
        lo, hi = EFFECT_BOUNDS[effect][key]
        if not lo <= number <= hi:
            raise ValueError(f"key '{key}' in [effects.{effect}] must be in [{lo}, {hi}], got {shown(value)}")


def effects_from_tables(tables: Mapping[str, object]) -> Effects:
    """Build Effects from the [effects] table of a vehicle file, validating every key."""
    if not isinstance(tables, Mapping):
        raise ValueError("[effects] must be a table of [effects.NAME] tables")
    values: dict[str, dict[str, float]] = {}
    for name, params in tables.items():
        if not isinstance(params, Mapping):
            raise ValueError(f"[effects.{name}] must be a table")
        if name == EXTRA_FORCE:
            params = flatten_extra_force(params)
        check_effect(name, params)
        values[name] = {k: float(v) for k, v in params.items()}
    return Effects(values)


def flatten_extra_force(tables: Mapping[str, object]) -> dict[str, object]:
    """{dof: {term: coefficient}} of a vehicle file -> {'dof.term': coefficient}."""
    flat: dict[str, object] = {}
    for dof, terms in tables.items():
        if dof not in force_terms.DOFS and dof != force_terms.SWELL:
            force_terms.parse_key(f"{dof}.constant")  # raises the one-line error with a hint
        if not isinstance(terms, Mapping):
            raise ValueError(f"[effects.extra_force.{dof}] must be a table of term = coefficient")
        for term, value in terms.items():
            flat[f"{dof}.{term}"] = value
    return flat


def nest_extra_force(flat: Mapping[str, float]) -> dict[str, dict[str, float]]:
    """{'dof.term': coefficient} -> {dof: {term: coefficient}} (the vehicle file's layout)."""
    out: dict[str, dict[str, float]] = {}
    for key, value in flat.items():
        dof, _, term = key.partition(".")
        out.setdefault(dof, {})[term] = float(value)
    return out
