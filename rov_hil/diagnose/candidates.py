"""The candidate effects a diagnosis tries, and what a flight must contain to reveal each.

Each candidate is one effect of the library (rov_hil.model.effects) with the parameters the fit
estimates. damping_scale has a linear and a quadratic multiplier per degree of freedom;
where a flight cannot tell the two apart (too narrow a range of speeds) the linear one is
tied to the quadratic one, so the degree of freedom gets one multiplier on both terms, and
the report says so. tether_drag fits its coefficient with the anchor where the vehicle file
puts it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rov_hil.diagnose.data import FlightData
from rov_hil.diagnose.segments import Variant
from rov_hil.model.effects import EFFECT_PARAMETERS
from rov_hil.model.vehicle import DOF_NAMES, Vehicle


@dataclass(frozen=True)
class Candidate:
    """One effect to fit: parameter names, start, bounds, difference step, plausible size."""

    effect: str
    params: tuple[str, ...]
    start: tuple[float, ...]
    lo: tuple[float, ...]
    hi: tuple[float, ...]
    step: tuple[float, ...]
    plausible: tuple[float, ...]  # a change the flight should show if the parameter matters
    to_effect: Callable[[np.ndarray], dict[str, float]]  # fitted vector -> [effects.NAME] table
    note: str = ""
    # ties[i] = j: parameter i may be tied to parameter j (follow its value) when the flight
    # cannot separate the two; -1: never tied.
    ties: tuple[int, ...] = ()

    @property
    def k(self) -> int:
        return len(self.params)

    @property
    def key(self) -> str:
        """What a fitted set calls this candidate: its effect (one that changes during the
        flight adds its time: it and the unchanging effect are two fits)."""
        return self.effect

    @property
    def resolution(self) -> tuple[float, ...]:
        """Smallest change from the vehicle file worth reporting (a tenth of the plausible size)."""
        return tuple(p / 10.0 for p in self.plausible)

    def vehicle(self, base: Vehicle, theta) -> Vehicle:
        """The base vehicle with this effect at theta (merged over any effects it carries);
        for physics that changes during the flight, as it is at the end."""
        table = self.to_effect(np.asarray(theta, dtype=float))
        return dataclasses.replace(base, effects=base.effects.with_effect(self.effect, table))

    def change_times(self) -> tuple[float, ...]:
        """When the physics this candidate fits changes during the flight (none: never)."""
        return ()

    def vehicle_at(self, base: Vehicle, theta, t_s: float) -> Vehicle:
        """The vehicle as it is at t_s (the same all flight unless the physics changes)."""
        return self.vehicle(base, theta)

    def variant(self, base: Vehicle, theta) -> Variant:
        times = self.change_times()
        if not times:
            return variant_of(self.vehicle(base, theta))
        first = self.vehicle_at(base, theta, -np.inf)
        later = tuple((t, self.vehicle_at(base, theta, t)) for t in times)
        return dataclasses.replace(variant_of(first), later=later)

    def tied(self, tie: np.ndarray) -> Candidate:
        """The candidate with parameters i where tie[i] >= 0 following parameter tie[i]."""
        tie = np.asarray(tie, dtype=int)
        if not (tie >= 0).any():
            return self
        pairs = [(i, int(j)) for i, j in enumerate(tie) if j >= 0]

        def to_effect(theta, _f=self.to_effect, _pairs=pairs):
            return _f(expand_ties(theta, _pairs))

        return dataclasses.replace(self, to_effect=to_effect)


def expand_ties(theta, pairs) -> np.ndarray:
    """theta with each tied parameter set to the value of the one it follows."""
    full = np.array(theta, dtype=float)
    for i, j in pairs:
        full[i] = full[j]
    return full


def variant_of(vehicle: Vehicle) -> Variant:
    """A replay variant of a vehicle: its gyro bias (if any) goes to the sensor side."""
    fx = vehicle.effects
    bias = (fx.get("gyro_bias", "p_rad_s"), fx.get("gyro_bias", "q_rad_s"), fx.get("gyro_bias", "r_rad_s"))
    return Variant(vehicle, bias)


def _direct(names: tuple[str, ...]):
    return lambda theta: {n: float(v) for n, v in zip(names, theta)}


DAMPING_PARAMS = tuple(f"{d}_{kind}" for d in DOF_NAMES for kind in ("linear", "quadratic"))


def _base(base: Vehicle, effect: str, name: str) -> float:
    return base.effects.get(effect, name)


def library(base: Vehicle, data: FlightData) -> tuple[list[Candidate], dict[str, str]]:
    """Candidates worth fitting on this flight, and effects the flight cannot reveal (why)."""
    cands: list[Candidate] = []
    unrevealed: dict[str, str] = {}
    levels = data.servo_levels
    t = data.servo_t_s
    if len(t) > 1:
        dwell = np.diff(np.concatenate([t, [t[-1]]]))[:, None]
        rev_s = (dwell * (levels < 0)).sum(axis=0)
        on_s = (dwell * (levels != 0)).sum(axis=0)
        transitions = int(np.sum(np.any(np.diff(levels, axis=0) != 0, axis=1)))
    else:
        rev_s = on_s = np.zeros(3)
        transitions = 0

    if data.has_position:
        names = ("north_m_s", "east_m_s", "down_m_s")
        cands.append(Candidate("current", names, tuple(_base(base, "current", n) for n in names),
                               (-1.0,) * 3, (1.0,) * 3, (0.005,) * 3, (0.03,) * 3, _direct(names)))
    elif "depth_m" in data.channels:
        cands.append(Candidate("current", ("down_m_s",), (_base(base, "current", "down_m_s"),), (-1.0,), (1.0,),
                               (0.005,), (0.03,), lambda th: {"down_m_s": float(th[0])},
                               note="horizontal current not identifiable without LOCAL_POSITION_NED"))
    else:
        unrevealed["current"] = "needs LOCAL_POSITION_NED or a depth sensor"

    cands.append(Candidate("buoyancy_offset", ("net_buoyancy_N",), (_base(base, "buoyancy_offset", "net_buoyancy_N"),),
                           (-10.0,), (10.0,), (0.05,), (0.3,), _direct(("net_buoyancy_N",))))
    cands.append(
        Candidate(
            "cb_offset",
            ("x_m", "y_m"),
            (_base(base, "cb_offset", "x_m"), _base(base, "cb_offset", "y_m")),
            (-0.1, -0.1),
            (0.1, 0.1),
            (0.001, 0.001),
            (0.005, 0.005),
            _direct(("x_m", "y_m")),
        )
    )

    reverse_ratio0 = (
        base.effects.get("reverse_thrust_ratio", "ratio")
        if "reverse_thrust_ratio" in base.effects.values
        else base.reverse_ratio
    )
    if rev_s.sum() >= 2.0:
        cands.append(
            Candidate(
                "reverse_thrust_ratio",
                ("ratio",),
                (reverse_ratio0,),
                (0.1,),
                (1.6,),
                (0.02,),
                (0.15,),
                _direct(("ratio",)),
            )
        )
    else:
        unrevealed["reverse_thrust_ratio"] = (
            f"no thruster ran in reverse (reverse time {rev_s.sum():.1f} s): reverse thrust asymmetry cannot show"
        )

    if transitions >= 4:
        cands.append(
            Candidate(
                "thruster_lag",
                ("time_constant_s",),
                (_base(base, "thruster_lag", "time_constant_s"),),
                (0.0,),
                (2.0,),
                (0.02,),
                (0.1,),
                _direct(("time_constant_s",)),
            )
        )
    else:
        unrevealed["thruster_lag"] = f"only {transitions} relay transitions: a thrust lag cannot show"

    gain_names = tuple(n for n in ("port", "starboard", "vertical") if n in base.thruster_names)
    used = [n for n in gain_names if on_s[base.thruster_names.index(n)] >= 2.0]
    if used:
        cands.append(
            Candidate(
                "thruster_gain",
                tuple(used),
                tuple(_base(base, "thruster_gain", n) for n in used),
                (0.2,) * len(used),
                (2.5,) * len(used),
                (0.01,) * len(used),
                (0.1,) * len(used),
                _direct(tuple(used)),
                note=""
                if len(used) == len(gain_names)
                else f"gain of {', '.join(sorted(set(gain_names) - set(used)))} not identifiable: never ran",
            )
        )
    else:
        unrevealed["thruster_gain"] = "no thruster ran: thrust gains cannot show"

    # Each linear multiplier may be tied to its degree of freedom's quadratic one (the one the
    # vehicle's damping mostly rests on at the speeds it flies).
    damping_ties = tuple(i + 1 if name.endswith("_linear") else -1 for i, name in enumerate(DAMPING_PARAMS))
    cands.append(
        Candidate(
            "damping_scale",
            DAMPING_PARAMS,
            tuple(_base(base, "damping_scale", n) for n in DAMPING_PARAMS),
            (0.1,) * 12,
            (8.0,) * 12,
            (0.02,) * 12,
            (0.5,) * 12,
            _direct(DAMPING_PARAMS),
            ties=damping_ties,
        )
    )
    am_start = tuple(_base(base, "added_mass_scale", d) for d in DOF_NAMES)
    cands.append(
        Candidate(
            "added_mass_scale", DOF_NAMES, am_start, (0.1,) * 6, (8.0,) * 6, (0.02,) * 6, (0.5,) * 6, _direct(DOF_NAMES)
        )
    )

    gnames = ("p_rad_s", "q_rad_s", "r_rad_s")
    cands.append(
        Candidate(
            "gyro_bias",
            gnames,
            tuple(_base(base, "gyro_bias", n) for n in gnames),
            (-0.3,) * 3,
            (0.3,) * 3,
            (0.001,) * 3,
            (0.003,) * 3,
            _direct(gnames),
        )
    )

    if data.has_position:
        cands.append(
            Candidate(
                "tether_drag",
                ("coefficient_N_s2_m3",),
                (_base(base, "tether_drag", "coefficient_N_s2_m3"),),
                (0.0,),
                (50.0,),
                (0.05,),
                (0.5,),
                lambda th: {"coefficient_N_s2_m3": float(th[0])},
                note="anchor held where the vehicle file puts it (default: tracker origin)",
            )
        )
    else:
        unrevealed["tether_drag"] = "needs LOCAL_POSITION_NED: the drag grows with the distance from the anchor"
    for name in EFFECT_PARAMETERS:
        assert name in unrevealed or any(c.effect == name for c in cands), name
    return cands, unrevealed
