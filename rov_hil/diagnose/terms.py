"""Finding the missing term, first half: the model's residual forces and the catalogue's terms.

When no named effect of the library explains a flight, the diagnosis asks what the missing
generalised force looks like. For each degree of freedom whose velocity the flight measures,
the residual force over a short window [a, b] is

    F_res = M_dof * ( (nu(b) - nu(a)) - integral_a^b f_model(x(t), tau(t)) dt ) / (b - a)

with nu the measured body velocity (smoothed at the window's ends), f_model the model's
acceleration at the measured state and the recorded thruster inputs, and M_dof the DOF's
inertia with added mass. This is the integral ("weak") form of SINDy: no measured signal is
differentiated, so sensor noise enters only through the two ends of each window. Over the
same windows, every term of the catalogue (rov_hil.model.force_terms: depth, body velocities,
their squares and products, sin(roll), sin(pitch), heading, time, supply sag, relay
states) is averaged; rov_hil.diagnose.regression regresses the residual force on them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rov_hil.diagnose.data import FlightData
from rov_hil.diagnose.segments import SegmentPlan, voltage_grid
from rov_hil.diagnose.smoothing import savgol_coefficients, savgol_smooth
from rov_hil.model.dynamics import plant_params, rates
from rov_hil.model.force_terms import (
    DOFS,
    N_TERMS,
    PRODUCT_TERMS,
    STATE_TERMS,
    STEP_TERMS,
    SWELL_TERMS,
    TERM_INDEX,
    TERMS,
    THRUSTER_TERMS,
    along_speeds,
    input_force,
    input_term_values,
    product_term_values,
    state_term_values,
    swell_settings,
)
from rov_hil.model.thrusters import allocation_matrix, thrust_law
from rov_hil.model.vehicle import Vehicle

GRID_DT_S = 0.02
WINDOW_S = 0.5
WINDOW_STEP_S = 0.1
# The lags' time constants the change scan probes with (ResidualForces.lag_probe): two
# bracket the lags a propeller shows (0.2 s to 0.65 s on the blind bench's flights).
LAG_PROBES_S = (0.25, 0.8)
SMOOTH_HALF_S = 0.12  # half-width of the local quadratic fit of the measured velocities
# DOF -> the measured channel of its body velocity (heave and surge/sway need positioning).
_VELOCITY_CHANNEL = {"surge": "u_m_s", "sway": "v_m_s", "heave": "w_m_s",
                     "roll": "p_rad_s", "pitch": "q_rad_s", "yaw": "r_rad_s"}


def _uniform(t: np.ndarray, y: np.ndarray, grid: np.ndarray) -> np.ndarray:
    return np.interp(grid, t, y)


def local_quadratic(grid_y: np.ndarray, dt_s: float, half_s: float) -> np.ndarray:
    """Savitzky-Golay smoothing (quadratic, centred) of a uniformly sampled signal."""
    n = max(int(round(half_s / dt_s)), 1)
    if len(grid_y) < 2 * n + 1:
        return grid_y.copy()
    return savgol_smooth(grid_y, 2 * n + 1, 2)


def _quaternion(roll, pitch, yaw) -> np.ndarray:
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])


@dataclass
class ResidualForces:
    """Residual generalised forces of one model over windows of a flight, and the terms."""

    dofs: tuple[str, ...]  # DOFs whose velocity the flight measures
    t_s: np.ndarray  # (W,) window centres
    segment: np.ndarray  # (W,) plan segment of each window
    held_out: np.ndarray  # (W,) bool
    force: dict[str, np.ndarray]  # dof -> (W,) N or N m
    theta: np.ndarray  # (W, N_TERMS) window means of every term
    usable: np.ndarray  # (N_TERMS,) bool: terms that vary on this flight
    inertia: dict[str, float]
    # What sensor noise alone puts into a window's residual force (one sigma), per DOF: the
    # smoothed velocity's noise at the window's two ends, over the window, times the inertia.
    floor: dict[str, float] = field(default_factory=dict)
    # The grid the windows average over: its first step of each window, the steps a window
    # spans, and the time since the flight's start and the depth at each step's middle (what
    # a periodic term's columns are made of, rov_hil.diagnose.periodic).
    starts: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    steps: int = 1
    grid_time_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    grid_depth_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    settings: dict[str, float] = field(default_factory=dict)  # the swell's period and decay, once found
    # The terms that may act on each DOF: a thruster's speed product only where the thruster
    # pushes (its allocation column's non-zero rows); every other term everywhere.
    allowed: dict[str, np.ndarray] = field(default_factory=dict)
    # What a thruster's lag acts through, which no term of the catalogue follows (W, 3 x
    # len(LAG_PROBES_S)): each thruster's contact level through a first-order lag of each
    # probe's time constant, less the level itself, over each window. A lagged thrust trails
    # the level by about that much times its gain, so a lag that changes during the flight
    # changes how the residual follows these (rov_hil.diagnose.changes).
    lag_probe: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))

    def rms(self, dof: str) -> float:
        return float(np.sqrt(np.mean(self.force[dof] ** 2)))

    def window_means(self, grid_values: np.ndarray) -> np.ndarray:
        """The windows' means of a quantity given at every grid step's middle."""
        cum = np.concatenate([[0.0], np.cumsum(grid_values)])
        return (cum[self.starts + self.steps] - cum[self.starts]) / self.steps


def _thrust(data: FlightData, vehicle: Vehicle, t0: float, steps: int, dt: float):
    """Step-mean thrust (steps, 3) from the relay history, the lag included, and the step
    means of the contact levels (steps, 3)."""
    tc = vehicle.effects.get("thruster_lag", "time_constant_s")
    pre = int(min(8.0 * tc, 20.0) / dt) + 1 if tc > 0 else 0
    volts = voltage_grid(data, np.array([t0 - pre * dt]), pre + steps, dt, vehicle)[:, :, 0]  # (n, 3)
    law = thrust_law(vehicle)
    target = law.thrust_N_array(volts)
    mid = t0 + dt * (np.arange(-pre, steps) + 0.5)
    supply = np.interp(mid, data.supply_t_s, data.supply_V)[:, None]
    span = np.maximum(supply - vehicle.deadband_V, 1e-9)
    level = np.where(
        np.abs(volts) > 0, np.sign(volts) * np.clip((np.abs(volts) - vehicle.deadband_V) / span, 0, 1), 0.0
    )
    if tc <= 0:
        return target[pre:], level[pre:]
    decay = np.exp(-dt / tc)
    gain = tc / dt * (1.0 - decay)
    thrust = target[0].copy()
    mean = np.empty_like(target)
    for i in range(len(target)):
        mean[i] = target[i] + (thrust - target[i]) * gain
        thrust = target[i] + (thrust - target[i]) * decay
    return mean[pre:], level[pre:]


def residual_forces(
    data: FlightData,
    vehicle: Vehicle,
    plan: SegmentPlan,
    gyro_bias_rad_s=(0.0, 0.0, 0.0),
    window_s: float = WINDOW_S,
    step_s: float = WINDOW_STEP_S,
) -> ResidualForces:
    """The residual forces of `vehicle` (its effects included) over windows inside the plan's
    segments, and every catalogue term averaged over the same windows."""
    ch = data.channels
    dofs = tuple(d for d in DOFS if _VELOCITY_CHANNEL[d] in ch)
    dt = GRID_DT_S
    t0, t1 = float(plan.t0_s.min()), float(plan.t0_s.max() + plan.length_s)
    # The grid's last edge and each segment's last window end are rounded alike (the
    # segments of a flight with a gap or a reboot in it do not start on one grid).
    steps = int(np.floor((t1 - t0) / dt + 1e-9))
    edges = t0 + dt * np.arange(steps + 1)
    mid = edges[:-1] + 0.5 * dt

    def measured(name: str, at: np.ndarray, smooth: bool) -> np.ndarray:
        c = ch[name]
        y = np.unwrap(c.values) if name == "yaw_rad" else c.values
        if not smooth:
            return np.interp(at, c.t_s, y)
        fine = np.arange(at[0] - 1.0, at[-1] + 1.0, dt)
        return np.interp(at, fine, local_quadratic(np.interp(fine, c.t_s, y), dt, SMOOTH_HALF_S))

    # The state at the step midpoints, from the measurements (lightly smoothed).
    x = np.zeros((13, steps))
    roll, pitch, yaw = (measured(n, mid, True) for n in ("roll_rad", "pitch_rad", "yaw_rad"))
    x[3:7] = _quaternion(roll, pitch, yaw)
    if "depth_m" in ch:
        x[2] = measured("depth_m", mid, True)
    if data.has_position:
        x[0], x[1] = measured("north_m", mid, True), measured("east_m", mid, True)
    bias = np.asarray(gyro_bias_rad_s, dtype=float)
    for k, name in enumerate(("u_m_s", "v_m_s", "w_m_s", "p_rad_s", "q_rad_s", "r_rad_s")):
        if name in ch:
            x[7 + k] = measured(name, mid, True) - (bias[k - 3] if k >= 3 else 0.0)

    params = plant_params(vehicle)
    thrust, level = _thrust(data, vehicle, t0, steps, dt)
    tau = allocation_matrix(vehicle) @ thrust.T  # (6, steps)
    supply = np.interp(mid, data.supply_t_s, data.supply_V)
    t_since = mid - data.t_start_s
    levels = [level[:, k] for k in range(3)]
    inputs = input_term_values(t_since, vehicle.supply_V - supply, levels)
    # The product terms at the measured states (the speeds through the water need every
    # body velocity measured); the swell's only once its period is known.
    speeds = None
    if all(_VELOCITY_CHANNEL[d] in ch for d in DOFS):
        nu = list(x[7:13])
        cur = np.array([vehicle.effects.get("current", c) for c in ("north_m_s", "east_m_s", "down_m_s")])
        if np.any(cur):
            from rov_hil.diagnose.data import body_velocity

            body = body_velocity(np.broadcast_to(cur, (steps, 3)), np.stack([roll, pitch, yaw], axis=1))
            nu[:3] = [nu[i] - body[:, i] for i in range(3)]
        speeds = along_speeds(allocation_matrix(vehicle), nu)
    swell = swell_settings(vehicle.effects.values.get("extra_force", {}))
    inputs.update(product_term_values(levels, speeds, t_since, x[2], swell))
    if params.has_extra:
        extra = input_force(params.extra_coef, inputs)
        tau = tau + np.array([np.broadcast_to(e, (steps,)) for e in extra])
    f = np.array(rates(x, tau, params))[7:13]  # (6, steps) model acceleration
    # Terms at the midpoints.
    theta_mid = np.zeros((steps, N_TERMS))
    for j, val in zip(STATE_TERMS, state_term_values(STATE_TERMS, x)):
        theta_mid[:, j] = val
    for j in STEP_TERMS:
        if j in inputs:
            theta_mid[:, j] = inputs[j]

    # Windows inside each segment, aligned with the grid.
    n_w, n_s = int(round(window_s / dt)), int(round(step_s / dt))
    starts, segs = [], []
    for s, ts in enumerate(plan.t0_s):
        a = int(np.ceil((ts - t0) / dt - 1e-9))
        b = int(np.floor((ts + plan.length_s - t0) / dt + 1e-9))
        for i in range(a, b - n_w + 1, n_s):
            starts.append(i)
            segs.append(s)
    starts = np.array(starts, dtype=int)
    segs = np.array(segs, dtype=int)
    ends = starts + n_w
    cum_f = np.concatenate([np.zeros((6, 1)), np.cumsum(f, axis=1)], axis=1) * dt
    cum_th = np.concatenate([np.zeros((1, N_TERMS)), np.cumsum(theta_mid, axis=0)], axis=0)
    theta = (cum_th[ends] - cum_th[starts]) / n_w
    inertia = dict(zip(DOFS, (params.m1, params.m2, params.m3, params.j4, params.j5, params.j6)))
    force = {}
    for k, dof in enumerate(DOFS):
        if dof not in dofs:
            continue
        name = _VELOCITY_CHANNEL[dof]
        nu = measured(name, edges, True) - (bias[k - 3] if k >= 3 else 0.0)
        dnu = nu[ends] - nu[starts]
        integral = cum_f[k, ends] - cum_f[k, starts]
        force[dof] = float(inertia[dof]) * (dnu - integral) / window_s
    half = max(int(round(SMOOTH_HALF_S / dt)), 1)
    gain = float(np.sqrt(np.sum(savgol_coefficients(2 * half + 1, 2) ** 2)))
    floor = {d: float(inertia[d]) * np.sqrt(2.0) * gain * ch[_VELOCITY_CHANNEL[d]].noise / window_s for d in dofs}
    spread = theta.std(axis=0)
    usable = spread > 1e-9
    usable[[j for j in PRODUCT_TERMS if j not in inputs]] = False
    usable[list(SWELL_TERMS)] = False  # proposed only with a period found in the residual (periodic.py)
    # A thruster that only ever ran one way has its on/off term equal to (plus or minus) its
    # level: the level stands for both (one of two identical columns, chosen the same way).
    for k, name in enumerate(THRUSTER_TERMS):
        lv = level[:, k]
        if np.all(lv >= -1e-9) or np.all(lv <= 1e-9):
            usable[TERM_INDEX[f"on_{name}"]] = False
    # The supply reading's own noise (after the reader's minute-long running mean) is not a
    # sag: a term of it would only fit chance.
    usable[TERMS.index(next(t for t in TERMS if t.name == "supply_sag_V"))] &= (
        spread[TERMS.index(next(t for t in TERMS if t.name == "supply_sag_V"))] > 0.02
    )
    usable[TERMS.index(next(t for t in TERMS if t.name == "constant"))] = True
    return ResidualForces(
        dofs,
        edges[starts] + 0.5 * window_s,
        segs,
        plan.held_out[segs],
        force,
        theta,
        usable,
        {d: float(v) for d, v in inertia.items()},
        floor,
        starts,
        n_w,
        t_since,
        x[2].copy(),
        {"swell.period_s": swell[0], "swell.decay_m": swell[1]} if swell else {},
        _allowed(allocation_matrix(vehicle), dofs),
        _window_means(np.hstack([lagged(level, tc, dt) - level for tc in LAG_PROBES_S]), starts, n_w),
    )


def lagged(level: np.ndarray, time_constant_s: float, dt_s: float) -> np.ndarray:
    """`level` (steps, k) through a first-order lag of the time constant, from its first value."""
    decay = np.exp(-dt_s / time_constant_s)
    out = np.empty_like(level)
    y = level[0].copy()
    for i in range(len(level)):
        y = level[i] + (y - level[i]) * decay
        out[i] = y
    return out


def _window_means(values: np.ndarray, starts: np.ndarray, steps: int) -> np.ndarray:
    cum = np.concatenate([np.zeros((1, values.shape[1])), np.cumsum(values, axis=0)], axis=0)
    return (cum[starts + steps] - cum[starts]) / steps


def _allowed(alloc: np.ndarray, dofs: tuple[str, ...]) -> dict[str, np.ndarray]:
    out = {}
    for dof in dofs:
        mask = np.ones(N_TERMS, dtype=bool)
        for k, name in enumerate(THRUSTER_TERMS[: alloc.shape[1]]):
            if alloc[DOFS.index(dof), k] == 0:
                mask[TERM_INDEX[f"on_{name}_x_speed"]] = False
        out[dof] = mask
    return out


__all__ = ["THRUSTER_TERMS", "ResidualForces", "residual_forces"]
