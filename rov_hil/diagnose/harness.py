"""Flights with a hidden effect: the test harness of the workflow (CI tests and the bench).

An effect is drawn from the library with a random magnitude in a range the vehicle could
plausibly have; the flight is flown by the same emulation `hil sim` uses, with sensor noise.
The diagnosis gets only the .tlog; the truth stays here.
"""

from __future__ import annotations

import dataclasses
import random
from dataclasses import dataclass
from pathlib import Path

from rov_hil.model.programmes import programme
from rov_hil.model.simulator import initial_state
from rov_hil.model.vehicle import Vehicle, load_vehicle

# Effects a harness flight carries (the whole library) and the "none" case.
HARNESS_EFFECTS = ("current", "buoyancy_offset", "cb_offset", "reverse_thrust_ratio", "thruster_lag",
                   "thruster_gain", "damping_scale", "added_mass_scale", "gyro_bias", "tether_drag")
REVEALED_DOFS = ("surge", "heave", "yaw")  # the DOFs the relay programme drives hard


def _signed(rng: random.Random, lo: float, hi: float) -> float:
    return rng.choice((-1.0, 1.0)) * rng.uniform(lo, hi)


def draw_effect(effect: str, rng: random.Random) -> dict[str, float]:
    """A random, physically plausible magnitude of one effect (its [effects.NAME] table)."""
    if effect == "current":
        return {"north_m_s": _signed(rng, 0.03, 0.2), "east_m_s": _signed(rng, 0.03, 0.2),
                "down_m_s": rng.uniform(-0.02, 0.02)}
    if effect == "buoyancy_offset":
        return {"net_buoyancy_N": _signed(rng, 0.4, 3.0)}
    if effect == "cb_offset":
        return {"x_m": _signed(rng, 0.002, 0.01), "y_m": _signed(rng, 0.002, 0.01)}
    if effect == "reverse_thrust_ratio":
        return {"ratio": rng.uniform(0.5, 0.85)}
    if effect == "thruster_lag":
        return {"time_constant_s": rng.uniform(0.15, 0.8)}
    if effect == "thruster_gain":
        gains = {"port": 1.0, "starboard": 1.0, "vertical": 1.0}
        which = rng.choice(tuple(gains))
        gains[which] = rng.choice((rng.uniform(0.6, 0.85), rng.uniform(1.15, 1.4)))
        return gains
    if effect == "damping_scale":
        # Both terms of one degree of freedom scaled, each by its own factor in the same sense
        # (a bigger or smaller body than modelled); the fit must tell them apart or tie them.
        dof = rng.choice(REVEALED_DOFS)
        lo, hi = (0.4, 0.7) if rng.random() < 0.5 else (1.5, 2.5)
        return {f"{dof}_linear": rng.uniform(lo, hi), f"{dof}_quadratic": rng.uniform(lo, hi)}
    if effect == "added_mass_scale":
        dof = rng.choice(REVEALED_DOFS)
        return {dof: rng.choice((rng.uniform(0.2, 0.5), rng.uniform(1.8, 3.0)))}
    if effect == "gyro_bias":
        return {k: _signed(rng, 0.004, 0.03) for k in ("p_rad_s", "q_rad_s", "r_rad_s")}
    if effect == "tether_drag":
        return {"coefficient_N_s2_m3": rng.uniform(0.5, 3.0)}
    raise ValueError(f"unknown effect '{effect}'")


@dataclass(frozen=True)
class HiddenFlight:
    """What the harness knows and the diagnosis must find: effect, parameters, the log."""

    effect: str  # a library name or "none"
    parameters: dict[str, float]
    path: Path
    duration_s: float
    programme_seed: int
    noise_seed: int


def vehicle_with(effect: str, parameters: dict[str, float], base: Vehicle | None = None) -> Vehicle:
    """The packaged vehicle (or base) carrying one effect ("none": unchanged)."""
    base = base or load_vehicle()
    if effect == "none":
        return base
    return dataclasses.replace(base, effects=base.effects.with_effect(effect, parameters))


def fly_hidden(effect: str, seed: int, out: str | Path, *, duration_s: float = 90.0,
               has_position: bool = True, programme_name: str = "mixed",
               also: dict[str, dict[str, float]] | None = None, params: dict[str, float] | None = None,
               change: tuple[float, dict[str, dict[str, float]]] | None = None, mess=None,
               start_depth_m: float = 5.0) -> HiddenFlight:
    """Fly the mixed relay programme with one randomly drawn effect (or none, or `params`)
    into out; `also`: further effects the vehicle carries, with given parameters; `change`:
    (t_s, {effect: parameters}): the physics changes during the flight (weed wraps a
    propeller), the vehicle carrying those effects from t_s on; `mess`: a
    rov_hil.sim.messy.Mess for the log on its way to the ground."""
    from rov_hil.model.dynamics import plant_params
    from rov_hil.model.thrusters import thrust_law
    from rov_hil.sim.simflight import fly_programme

    rng = random.Random(seed)
    drawn = draw_effect(effect, rng) if effect != "none" else {}
    params = dict(params) if params is not None else drawn
    vehicle = vehicle_with(effect, params)
    for name, values in (also or {}).items():
        vehicle = vehicle_with(name, values, vehicle)
    prog_seed, noise_seed = rng.randrange(1, 10**6), rng.randrange(1, 10**6)
    observer = None
    if change is not None:
        at_s, later = change
        after = vehicle
        for name, values in later.items():
            after = vehicle_with(name, values, after)

        def observer(sim) -> None:
            if sim.t_s >= at_s and sim.vehicle is not after:
                # What a step reads of the vehicle: its plant constants, thrust law and lag.
                sim.vehicle, sim.params, sim.law = after, plant_params(after), thrust_law(after)
                sim.lag_time_constant_s = after.effects.get("thruster_lag", "time_constant_s")

    fly_programme(vehicle, programme(programme_name, seed=prog_seed), duration_s, out, seed=noise_seed,
                  has_position=has_position, state0=initial_state((0.0, 0.0, start_depth_m)), observer=observer)
    if mess is not None:
        from rov_hil.sim.messy import mess_up

        mess_up(out, mess)
    return HiddenFlight(effect, params, Path(out), duration_s, prog_seed, noise_seed)
