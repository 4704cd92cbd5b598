"""Physical effects outside the diagnosis's library, for blind tests of "unexplained".

Each is something a real pool vehicle may have that no named effect of the library is:

- `compressible_float`: a float with trapped air (a sealed PVC tube that flexes, a foam
  float with open cells) loses volume with depth by Boyle's law, so the vehicle grows
  heavier as it dives: a vertical force that follows depth. At the depth it was trimmed at
  (the flight's start) it is zero, so no constant offset stands in for it.
- `hull_lift`: a bent skid or an asymmetric frame makes lift in forward motion: a side force
  and a yaw moment proportional to u |u| (they persist while the vehicle coasts, so a
  thruster-gain asymmetry, which acts only while the thrusters run, cannot stand in).
- `vertical_wash`: the vertical thruster's wash strikes a cross member off the centre line:
  a pitch moment while it runs, in proportion to its relay level (no thrust-law, lag or CB
  change gives a moment that appears with the vertical relay alone).
- `compass_deviation`: hard-iron deviation of the compass from the thruster motors'
  magnets: the reported heading is off by A sin(heading) + B cos(heading). A sensor effect
  on yaw alone (the gyro is fine); no force explains it.
- `speed_thrust`: the propellers lose thrust with the water's speed along them (an open-water
  curve K_T = K_T0 (1 - J / J0)): each thruster's thrust falls by |T| x V_a / V0, with V_a
  the water's speed along it. The library's thrust law knows no speed.
- `swell`: a surface swell: a vertical force A sin(2 pi t / T + phase) x exp(-depth / L) on a
  vehicle flown near the surface (a wave's orbital motion decays with depth).
- `thruster_compass`: the compass reads off while a thruster runs (its motor current's
  field): the heading is off by a few degrees per running thruster. A sensor effect: the
  gyro shows no turn, so no force explains it.

The harness flies them by the same emulation `hil sim` uses: the forces through the
simulator's disturbance input, evaluated from the vehicle's state at every 5 ms step; the
compass deviation on the ATTITUDE messages as they go into the log. The diagnosis sees only
the .tlog. A "correct found term" is one of `expected_terms` (DOF.term) for the effect.
"""

from __future__ import annotations

import dataclasses
import math
import random
from dataclasses import dataclass
from pathlib import Path

from rov_hil.model.force_terms import along_speeds
from rov_hil.model.programmes import programme
from rov_hil.model.simulator import initial_state, water_velocity
from rov_hil.model.vehicle import Vehicle, load_vehicle

OUTSIDE_EFFECTS = ("compressible_float", "hull_lift", "vertical_wash", "compass_deviation")
START_DEPTH_M = 5.0
SWELL_START_DEPTH_M = 0.8  # a swell is felt near the surface
ATMOSPHERE_M = 10.33  # metres of fresh water per atmosphere

# DOF.term of the catalogue that describe each effect (a found term among these is correct).
EXPECTED_TERMS = {
    "compressible_float": {"heave.depth_m"},
    "hull_lift": {"sway.u_abs_u", "sway.u2", "yaw.u_abs_u", "yaw.u2"},
    "vertical_wash": {"pitch.relay_vertical"},
    "compass_deviation": set(),  # a sensor effect: no force term is right
    "speed_thrust": {f"{dof}.on_{t}_x_speed" for dof in ("surge", "heave", "yaw")
                     for t in ("port", "starboard", "vertical")},
    "swell": {"heave.swell_sin", "heave.swell_cos"},
    "thruster_compass": set(),
}
SENSOR_EFFECTS = ("compass_deviation", "thruster_compass")  # on the log's readings, not the physics


def draw_outside(effect: str, rng: random.Random) -> dict[str, float]:
    """A random, physically plausible magnitude of one outside effect."""
    sign = rng.choice((-1.0, 1.0))
    if effect == "compressible_float":
        return {"air_volume_l": rng.uniform(0.8, 2.0)}  # trapped air at the trim depth
    if effect == "hull_lift":
        cy = sign * rng.uniform(3.0, 6.0)  # N per (m/s)^2
        return {"side_N_s2_m2": cy, "yaw_N_m_s2_m2": cy * rng.uniform(0.08, 0.15) * rng.choice((-1.0, 1.0))}
    if effect == "vertical_wash":
        return {"pitch_N_m": sign * rng.uniform(0.25, 0.6)}
    if effect == "compass_deviation":
        return {
            "sin_deg": rng.choice((-1, 1)) * rng.uniform(3.0, 7.0),
            "cos_deg": rng.choice((-1, 1)) * rng.uniform(3.0, 7.0),
        }
    if effect == "speed_thrust":
        return {"v0_m_s": rng.uniform(1.5, 4.0)}  # the advance speed at which thrust would vanish
    if effect == "swell":
        return {"amplitude_N": rng.uniform(0.4, 1.5), "period_s": rng.uniform(2.5, 8.0),
                "decay_m": rng.uniform(0.5, 2.0), "phase_rad": rng.uniform(-math.pi, math.pi)}
    if effect == "thruster_compass":
        return {f"{t}_deg": rng.choice((-1.0, 1.0)) * rng.uniform(2.0, 6.0) for t in ("port", "starboard", "vertical")}
    raise ValueError(f"unknown outside effect '{effect}'")


class OutsideForce:
    """The simulator's disturbance input as a generalised force of the vehicle's state now
    (the step's start: the forces vary slowly against a 5 ms step)."""

    def __init__(self, sim, effect: str, params: dict[str, float], rho_g: float) -> None:
        self.sim, self.effect, self.params, self.rho_g = sim, effect, params, rho_g
        self._t = None
        self._f = (0.0,) * 6

    def _force(self) -> tuple[float, ...]:
        x = self.sim.x
        qw, qx, qy, qz = x[3:7]
        u = x[7]
        if self.effect == "compressible_float":
            depth = max(x[2], 0.0)
            vol0 = self.params["air_volume_l"] / 1000.0
            vol = vol0 * (ATMOSPHERE_M + START_DEPTH_M) / (ATMOSPHERE_M + depth)
            down = self.rho_g * (vol0 - vol)  # lost buoyancy pulls down (NED +z)
            # NED down in body axes: the third row of R.
            g = (2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy))
            return (down * g[0], down * g[1], down * g[2], 0.0, 0.0, 0.0)
        if self.effect == "hull_lift":
            lift = u * abs(u)
            return (0.0, self.params["side_N_s2_m2"] * lift, 0.0, 0.0, 0.0, self.params["yaw_N_m_s2_m2"] * lift)
        if self.effect == "vertical_wash":
            vertical = self.sim.relays.contacts(self.sim.t_s)[2]
            return (0.0, 0.0, 0.0, 0.0, self.params["pitch_N_m"] * vertical, 0.0)
        if self.effect == "speed_thrust":
            sim = self.sim
            thrust = sim.law.thrust_N([c * sim.supply_V for c in sim.relays.contacts(sim.t_s)])
            speeds = along_speeds(sim._alloc, water_velocity(x, sim.params))
            loss = [-abs(t) * va / self.params["v0_m_s"] for t, va in zip(thrust, speeds)]
            return tuple(float(sum(sim._alloc[i, k] * loss[k] for k in range(len(loss)))) for i in range(6))
        if self.effect == "swell":
            p = self.params
            t = self.sim.t_s - (self.sim.t_start_s or 0.0)
            down = p["amplitude_N"] * math.sin(2 * math.pi * t / p["period_s"] + p["phase_rad"]) * math.exp(
                -max(x[2], 0.0) / p["decay_m"])
            g = (2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy))
            return (down * g[0], down * g[1], down * g[2], 0.0, 0.0, 0.0)
        return (0.0,) * 6

    def __getitem__(self, i: int) -> float:
        if self._t != self.sim.t_s:
            self._t = self.sim.t_s
            self._f = self._force()
        return self._f[i]

    def __len__(self) -> int:
        return 6


def deviate_compass(path: Path, sin_deg: float = 0.0, cos_deg: float = 0.0,
                    per_thruster_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
    """Rewrite a .tlog's ATTITUDE headings with a deviation of the compass: hard-iron
    (A sin(heading) + B cos(heading)) and per running thruster (the relay levels of the last
    SERVO_OUTPUT_RAW: its motor current's field)."""
    from rov_hil.core.attitude import wrap_pi
    from rov_hil.link.frame_codec import Codec
    from rov_hil.link.tlog import TlogWriter, read_tlog
    from rov_hil.telemetry import Attitude, ServoOutputRaw

    entries = list(read_tlog(path))
    codecs: dict[tuple[int, int], Codec] = {}
    levels = (0, 0, 0)
    path.unlink()
    with TlogWriter(path) as out:
        for e in entries:
            f = e.frame
            rec = f.record
            if isinstance(rec, ServoOutputRaw):
                levels = rec.levels
            if isinstance(rec, Attitude):
                psi = rec.yaw_rad
                dev = math.radians(sin_deg) * math.sin(psi) + math.radians(cos_deg) * math.cos(psi)
                dev += sum(math.radians(d) * abs(lv) for d, lv in zip(per_thruster_deg, levels))
                rec = dataclasses.replace(rec, yaw_rad=float(wrap_pi(psi + dev)))
            codec = codecs.setdefault((f.src_system, f.src_component), Codec(f.src_system, f.src_component))
            out.write(codec.encode(rec), e.t_wall_usec)


@dataclass(frozen=True)
class OutsideFlight:
    """What the harness knows: the outside effect, its parameters, the log."""

    effect: str
    parameters: dict[str, float]
    path: Path
    duration_s: float
    expected_terms: frozenset[str]


def fly_outside(
    effect: str,
    seed: int,
    out: str | Path,
    *,
    duration_s: float = 90.0,
    base: Vehicle | None = None,
    programme_name: str = "mixed",
    params: dict[str, float] | None = None,
    mess=None,
) -> OutsideFlight:
    """Fly the mixed relay programme with one outside effect of random magnitude (or
    `params`); `mess`: a rov_hil.sim.messy.Mess for the log on its way to the ground."""
    from rov_hil.sim.simflight import fly_programme

    rng = random.Random(seed)
    drawn = draw_outside(effect, rng)
    params = dict(params) if params is not None else drawn
    vehicle = base or load_vehicle()
    prog_seed, noise_seed = rng.randrange(1, 10**6), rng.randrange(1, 10**6)
    rho_g = vehicle.rho_kg_m3 * vehicle.g_m_s2

    def install(sim) -> None:
        if effect not in SENSOR_EFFECTS and not isinstance(sim.tau_disturbance, OutsideForce):
            sim.tau_disturbance = OutsideForce(sim, effect, params, rho_g)

    out = Path(out)
    fly_programme(
        vehicle,
        programme(programme_name, seed=prog_seed),
        duration_s,
        out,
        seed=noise_seed,
        state0=initial_state((0.0, 0.0, SWELL_START_DEPTH_M if effect == "swell" else START_DEPTH_M)),
        observer=install,
    )
    if effect == "compass_deviation":
        deviate_compass(out, params["sin_deg"], params["cos_deg"])
    elif effect == "thruster_compass":
        deviate_compass(out, per_thruster_deg=tuple(params[f"{t}_deg"] for t in ("port", "starboard", "vertical")))
    if mess is not None:
        from rov_hil.sim.messy import mess_up

        mess_up(out, mess)
    return OutsideFlight(effect, params, out, duration_s, frozenset(EXPECTED_TERMS[effect]))


__all__ = ["EXPECTED_TERMS", "OUTSIDE_EFFECTS", "SENSOR_EFFECTS", "OutsideFlight",
           "deviate_compass", "draw_outside", "fly_outside"]
