"""Stateful wrappers around the pure model: one vehicle in real time, or a batch as arrays.

The chain per step is the physical one: relay levels -> contacts (after the switch delay)
-> terminal voltage -> thrust law -> optional first-order thrust lag -> allocation -> RK4.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np

from rov_hil.core.attitude import euler_from_quaternion, quaternion_from_euler
from rov_hil.model import batch_kernel
from rov_hil.model.dynamics import STATE_SIZE, PlantParams, plant_params, rates, rotation_elements, stack_params
from rov_hil.model.force_terms import (
    PRODUCT_TERMS,
    STEP_TERMS,
    TERM_INDEX,
    TERMS,
    along_speeds,
    input_force,
    input_term_values,
    product_term_values,
    swell_settings,
)
from rov_hil.model.integrate import rk4_step, rk4_step_batch
from rov_hil.model.relays import RelayBank, RelayMode, to_us, vertical_channels
from rov_hil.model.thrusters import allocation_matrix, lag_factors, lag_piece, lagged, thrust_law
from rov_hil.model.vehicle import Vehicle

DEFAULT_DT_S = 0.005  # 200 Hz: resolves the 10 ms relay delay and 50 ms dwell


def vertical_relays(bank: RelayBank, vehicle: Vehicle) -> None:
    """The vertical thrusters' own modulation (rov_hil.model.relays.vertical_channels)."""
    vertical_channels(bank.banks, 0, vehicle)


def initial_state(
    position_ned_m: Sequence[float] = (0.0, 0.0, 0.0),
    euler_rad: Sequence[float] = (0.0, 0.0, 0.0),
    nu: Sequence[float] = (0.0,) * 6,
) -> list[float]:
    """A 13-component state from position, zyx Euler angles and body velocity."""
    return [*map(float, position_ned_m), *quaternion_from_euler(*euler_rad), *map(float, nu)]


@dataclass(frozen=True)
class SimSnapshot:
    """What the plant is doing at one instant (inputs to the sensor emulation)."""

    t_s: float
    position_ned_m: tuple[float, float, float]
    euler_rad: tuple[float, float, float]
    nu: tuple[float, float, float, float, float, float]
    velocity_ned_m_s: tuple[float, float, float]
    specific_force_body_m_s2: tuple[float, float, float]
    relay_levels: tuple[int, ...]
    contact_levels: tuple[int, ...]
    thrust_N: tuple[float, ...]


class Simulator:
    """One vehicle: holds state, relays and thrust lag; step() advances by dt_s."""

    def __init__(
        self,
        vehicle: Vehicle,
        *,
        dt_s: float = DEFAULT_DT_S,
        relay_mode: RelayMode = "synchronous",
        state: Sequence[float] | None = None,
        relay_cycle_s: float | None = None,
    ) -> None:
        self.vehicle = vehicle
        self.dt_s = dt_s
        self.params: PlantParams = plant_params(vehicle)
        self.law = thrust_law(vehicle)
        self._alloc_rows = tuple(tuple(float(c) for c in row) for row in allocation_matrix(vehicle))
        self.lag_time_constant_s = vehicle.effects.get("thruster_lag", "time_constant_s")
        n = len(vehicle.thrusters)
        self.relays = RelayBank(
            n, min_dwell_s=vehicle.min_dwell_s, switch_delay_s=vehicle.switch_delay_s, mode=relay_mode,
            cycle_s=relay_cycle_s, budget=vehicle.relay_budget,  # the budget sets the cycle unless given
        )
        if relay_mode == "synchronous":
            vertical_relays(self.relays, vehicle)
        self.supply_V = vehicle.supply_V
        self.t_s = 0.0
        self.x: list[float] = list(state) if state is not None else initial_state()
        self.thrust_N: list[float] = [0.0] * n
        self.demands: list[float] = [0.0] * n
        self._forced = False
        self.tau_disturbance: Sequence[float] | None = None
        self._tau = [0.0] * 6
        # [effects.extra_force] terms of time, supply and relay states, and their products with
        # the state (at the step's start): added to tau per step.
        self._input_coef = self.params.extra_coef if _has_input_terms(self.params) else None
        self._products = _has_product_terms(self.params)
        self._swell = swell_settings(vehicle.effects.values.get("extra_force", {}))
        self._alloc = allocation_matrix(vehicle)
        self._input_coef_source = self.params.extra_coef
        self.t_start_s: float | None = None  # the clock at the first step: "time since the start"

    def reset(self, state: Sequence[float], t_s: float = 0.0) -> None:
        """Restart from a given state with thrust and relays at rest."""
        self.x = list(map(float, state))
        self.t_s = t_s
        self.t_start_s = t_s
        self.thrust_N = [0.0] * len(self.thrust_N)

    def set_demands(self, demands: Sequence[float]) -> None:
        """Continuous demands in [-1, 1] per thruster; the relay bank quantises them."""
        self.demands = [float(d) for d in demands]
        self._forced = False

    def set_levels(self, levels: Sequence[int], at_s: float | None = None) -> None:
        """Relay levels given directly (replay of a log, or a real board's outputs), commanded
        now or at at_s (a log's stamp inside the coming step: the contacts follow exactly
        switch_delay_s after it, and the step applies the change where it falls)."""
        self._forced = True
        self.relays.force(self.t_s if at_s is None else at_s, levels)

    def step(self) -> None:
        """Advance the plant by dt_s."""
        if not self._forced:
            self.relays.command(self.t_s, self.demands)
        contacts = self.relays.contacts(self.t_s)
        changes = self.relays.contact_changes(self.t_s, self.t_s + self.dt_s)
        if any(changes):
            # A contact changes inside the step (a replayed log's relay change stamped off the
            # step grid): the step's force is the exact mean over the pieces between changes.
            thrust, contacts = self._piecewise_thrust(contacts, changes)
        else:
            target = self.law.thrust_N([c * self.supply_V for c in contacts])
            tc = self.lag_time_constant_s
            if tc > 0.0:
                decay, mean_gain = lag_factors(self.dt_s, tc)
                thrust, self.thrust_N = map(list, zip(*(lagged(t, g, decay, mean_gain)
                                                         for t, g in zip(self.thrust_N, target))))
            else:
                thrust = self.thrust_N = target
        self._tau = [sum(b * t for b, t in zip(row, thrust)) for row in self._alloc_rows]
        if self.t_start_s is None:
            self.t_start_s = self.t_s
        if self.params.extra_coef is not self._input_coef_source:
            # The params were replaced (a firmware parameter change): look again.
            self._input_coef_source = self.params.extra_coef
            self._input_coef = self.params.extra_coef if _has_input_terms(self.params) else None
            self._products = _has_product_terms(self.params)
        if self._input_coef is not None:
            since = self.t_s - self.t_start_s
            values = input_term_values(since, self.vehicle.supply_V - self.supply_V, contacts)
            if self._products:
                speeds = along_speeds(self._alloc, water_velocity(self.x, self.params))
                values.update(product_term_values(contacts, speeds, since, self.x[2], self._swell))
            extra = input_force(self._input_coef, values)
            self._tau = [a + float(b) for a, b in zip(self._tau, extra)]
        x = rk4_step(self.x, self._tau, self.dt_s, self.params, self.tau_disturbance)
        if self.params.has_extra:
            x = [float(c) for c in x]  # the extra force's coefficients are numpy scalars
        if not all(math.isfinite(c) for c in x):
            raise FloatingPointError(f"model state became non-finite at t={self.t_s:.3f} s")
        self.x = x
        self._t_us += to_us(self.dt_s)

    @property
    def t_s(self) -> float:
        """The plant's clock, kept in integer microseconds (no drift over any flight)."""
        return self._t_us / 1e6

    @t_s.setter
    def t_s(self, value: float) -> None:
        self._t_us = to_us(value)

    def _piecewise_thrust(self, contacts: Sequence[int], changes) -> tuple[list[float], list[float]]:
        """Step-mean thrust and contact levels when contacts change at microseconds inside
        the step (the lag, if any, followed exactly through each piece)."""
        t0, dt_us = self._t_us, to_us(self.dt_s)
        cuts = sorted({t for ch in changes for t, _ in ch})
        level = list(contacts)
        edges = [t0, *cuts, t0 + dt_us]
        tc = self.lag_time_constant_s
        total = [0.0] * len(level)
        mean_level = [0.0] * len(level)
        for a, b in zip(edges[:-1], edges[1:]):
            for k, ch in enumerate(changes):
                for t, lv in ch:
                    if t == a:
                        level[k] = lv
            h = (b - a) / 1e6
            target = self.law.thrust_N([c * self.supply_V for c in level])
            for k, g in enumerate(target):
                mean_level[k] += level[k] * h
                if tc > 0.0:
                    integral, self.thrust_N[k] = lag_piece(self.thrust_N[k], g, h, tc)
                    total[k] += integral
                else:
                    total[k] += g * h
        if tc <= 0.0:
            self.thrust_N = self.law.thrust_N([c * self.supply_V for c in level])
        return [x / self.dt_s for x in total], [x / self.dt_s for x in mean_level]

    def run(self, duration_s: float) -> None:
        """Step for a duration (rounded to whole steps)."""
        for _ in range(int(round(duration_s / self.dt_s))):
            self.step()

    def snapshot(self) -> SimSnapshot:
        """Current pose, velocities and specific force (what ideal sensors would read)."""
        x = self.x
        xdot = rates(x, self._tau, self.params, self.tau_disturbance)
        return snapshot_from_state(
            self.t_s, x, xdot, self.vehicle.g_m_s2, self.relays.levels, self.relays.contacts(self.t_s), self.thrust_N
        )


def _has_input_terms(p: PlantParams) -> bool:
    return bool(p.has_extra and np.any(np.asarray(p.extra_coef)[..., list(STEP_TERMS)]))


def _has_product_terms(p: PlantParams) -> bool:
    return bool(p.has_extra and np.any(np.asarray(p.extra_coef)[..., list(PRODUCT_TERMS)]))


def input_term_names(vehicle: Vehicle) -> tuple[str, ...]:
    """Terms held over a step (time, supply, relays, and their products with the state)
    the vehicle's [effects.extra_force] uses."""
    table = vehicle.effects.values.get("extra_force")
    if not table:
        return ()  # a batch asks this of every column: most carry no extra force
    names = {key.partition(".")[2] for key, value in table.items() if value != 0}
    return tuple(TERMS[j].name for j in STEP_TERMS if TERMS[j].name in names)


def water_velocity(x, params: PlantParams) -> tuple:
    """Body velocity through the water (u, v, w, p, q, r): the state's over ground less the
    current in body axes."""
    u, v, w, p, q, r = x[7:13]
    if not params.has_current:
        return (u, v, w, p, q, r)
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation_elements(*x[3:7])
    cn, ce, cd = params.current_n, params.current_e, params.current_d
    return (u - (r00 * cn + r10 * ce + r20 * cd), v - (r01 * cn + r11 * ce + r21 * cd),
            w - (r02 * cn + r12 * ce + r22 * cd), p, q, r)


def snapshot_from_state(t_s, x, xdot, g_m_s2, levels, contacts, thrust) -> SimSnapshot:
    """Assemble a SimSnapshot from a state and its derivative."""
    qw, qx, qy, qz = x[3:7]
    u, v, w, p, q, r = x[7:13]
    du, dv, dw = xdot[7:10]
    # Gravity direction in body axes = third row of R (NED z is down).
    gx = 2.0 * (qx * qz - qw * qy)
    gy = 2.0 * (qy * qz + qw * qx)
    gz = 1.0 - 2.0 * (qx * qx + qy * qy)
    # Specific force = inertial acceleration of the body origin minus gravity, in body axes.
    fx = du + (q * w - r * v) - g_m_s2 * gx
    fy = dv + (r * u - p * w) - g_m_s2 * gy
    fz = dw + (p * v - q * u) - g_m_s2 * gz
    return SimSnapshot(
        t_s=t_s,
        position_ned_m=(x[0], x[1], x[2]),
        euler_rad=tuple(euler_from_quaternion(float(qw), float(qx), float(qy), float(qz))),
        nu=(u, v, w, p, q, r),
        velocity_ned_m_s=(xdot[0], xdot[1], xdot[2]),
        specific_force_body_m_s2=(fx, fy, fz),
        relay_levels=tuple(levels),
        contact_levels=tuple(contacts),
        thrust_N=tuple(thrust),
    )


def _take_params(p: PlantParams, index: np.ndarray) -> PlantParams:
    """Columns `index` of a stacked PlantParams (flags stay as they are)."""
    out = {}
    for f in fields(PlantParams):
        val = getattr(p, f.name)
        if f.name in ("lin", "quad"):
            out[f.name] = tuple(np.asarray(c)[index] for c in val)
        elif f.name.startswith("has_"):
            out[f.name] = val
        else:
            out[f.name] = np.asarray(val)[index]
    return PlantParams(**out)


def simulate_batch(
    x0: np.ndarray,
    voltages_V: np.ndarray,
    dt_s: float,
    vehicles: Vehicle | Sequence[Vehicle],
    *,
    thrust0_N: np.ndarray | None = None,
    inputs: dict[str, np.ndarray] | None = None,
    kernel: str = "auto",
) -> np.ndarray:
    """Step N vehicles at once: x0 (13, N), voltages (steps, n_thr, N) -> states (steps+1, 13, N).

    `vehicles` is one vehicle for all N, or N vehicles (parameter sets) sharing a thruster
    layout. Voltages are the terminal voltages the contacts apply during each step.
    `inputs`: what [effects.extra_force]'s input terms need, each (steps, N) per step:
    "time_s" (since the start), "supply_sag_V", "relay_port" ... (contact levels, step
    means), and each product term it uses by name ("on_port_x_speed", "swell_sin" ...: the
    caller evaluates them, at the step's start); a vehicle whose extra force uses one that is
    not given is refused.
    `kernel`: "auto" steps on the compiled kernel (rov_hil.model.batch_kernel) when numba is
    installed and the vehicles allow it, else on numpy; "numpy" or "compiled" insist.
    """
    x0 = np.asarray(x0, dtype=float)
    if x0.ndim != 2 or x0.shape[0] != STATE_SIZE:
        raise ValueError(f"x0 must have shape (13, N), got {x0.shape}")
    n = x0.shape[1]
    steps = voltages_V.shape[0]
    if isinstance(vehicles, Vehicle):
        vehicle_list = [vehicles]
        params = plant_params(vehicles)
        inverse = np.zeros(1, dtype=int)
    else:
        given = list(vehicles)
        if len(given) != n:
            raise ValueError(f"{len(given)} vehicles for a batch of {n}")
        # Per-vehicle set-up once per distinct vehicle object: a batch of log segments x
        # parameter sets repeats each vehicle many times.
        slot: dict[int, int] = {}
        vehicle_list = []
        for v in given:
            if id(v) not in slot:
                slot[id(v)] = len(vehicle_list)
                vehicle_list.append(v)
        inverse = np.array([slot[id(v)] for v in given], dtype=int)
        params = _take_params(stack_params([plant_params(v) for v in vehicle_list]), inverse)
    alloc = allocation_matrix(vehicle_list[0])
    for v in vehicle_list[1:]:
        if not np.allclose(allocation_matrix(v), alloc):
            raise ValueError("a batch must share one thruster layout")
    laws = [thrust_law(v) for v in vehicle_list]
    k = np.array([law.k_N_per_V for law in laws])[inverse, None]  # (V, 1) broadcasting over thrusters
    dead = np.array([law.deadband_V for law in laws])[inverse, None]
    ratio = np.array([law.reverse_ratio for law in laws])[inverse, None]
    gains = np.array([law.gains for law in laws])[inverse]
    tcs = np.array([v.effects.get("thruster_lag", "time_constant_s") for v in vehicle_list])[inverse]
    # The step's force is the lag's exact mean over the step (as Simulator.step); without
    # a lag both factors are 0 and the force is the target itself.
    safe_tc = np.where(tcs > 0, tcs, 1.0)
    decay = np.where(tcs > 0, np.exp(-dt_s / safe_tc), 0.0)[:, None]
    mean_gain = np.where(tcs > 0, safe_tc / dt_s * (1.0 - decay[:, 0]), 0.0)[:, None]
    # Shapes below: thrust (n_thr, N); per-vehicle constants transposed to (n_thr or 1, N).
    k, dead, ratio, gains, decay, mean_gain = (a.T for a in (k, dead, ratio, gains, decay, mean_gain))

    input_coef = params.extra_coef if _has_input_terms(params) else None
    if input_coef is not None:
        names = tuple(TERMS[j].name for j in STEP_TERMS if np.any(np.asarray(input_coef)[..., j]))
        given = inputs or {}
        for name in names:
            product = TERMS[TERM_INDEX[name]].kind == "product"
            source = f"relay_{name[3:]}" if name.startswith("on_") and not product else name
            if source not in given:
                raise ValueError(f"[effects.extra_force] uses '{name}': simulate_batch needs inputs['{source}']")
    thrust = np.zeros((alloc.shape[1], n)) if thrust0_N is None else np.array(thrust0_N, dtype=float)
    tau_in = None  # (steps, 6, N): the input terms' force of every step, added to the thrusters'
    if input_coef is not None:
        levels = [inputs[f"relay_{t}"] if f"relay_{t}" in inputs else 0.0 for t in ("port", "starboard", "vertical")]
        values = input_term_values(inputs.get("time_s", 0.0), inputs.get("supply_sag_V", 0.0), levels)
        values.update({j: inputs[TERMS[j].name] for j in PRODUCT_TERMS if TERMS[j].name in inputs})
        extra = input_force(input_coef, values)
        tau_in = np.stack([np.broadcast_to(e, (steps, n)) for e in extra], axis=1)
    if kernel not in ("auto", "numpy", "compiled"):
        raise ValueError(f"kernel must be auto, numpy or compiled, not {kernel!r}")
    if kernel != "numpy":
        why = batch_kernel.supported(params, "plant")
        if why is None:
            return batch_kernel.run_plant(params, x0, np.asarray(voltages_V, dtype=float), dt_s, k, dead, ratio,
                                          gains, decay, mean_gain, alloc, np.ascontiguousarray(thrust), tau_in)
        if kernel == "compiled":
            raise RuntimeError(f"the compiled kernel cannot run this batch: {why}")
    out = np.empty((steps + 1, STATE_SIZE, n))
    out[0] = x0
    x = x0
    for i in range(steps):
        volts = voltages_V[i]
        excess = np.maximum(np.abs(volts) - dead, 0.0)
        target = np.sign(volts) * k * excess * gains
        target = np.where(volts < 0, target * ratio, target)
        step_thrust = target + (thrust - target) * mean_gain
        thrust = target + (thrust - target) * decay
        tau = alloc @ step_thrust
        if tau_in is not None:
            tau = tau + tau_in[i]
        x = rk4_step_batch(x, tau, dt_s, params)
        out[i + 1] = x
    return out
