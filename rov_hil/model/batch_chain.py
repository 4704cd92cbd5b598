"""The whole actuator chain for N vehicles at once: relay bank -> contacts -> thrust -> RK4.

`RelayBankBatch` is `RelayBank` (time-proportioning mode) on (n_thr, N) arrays: the same
sigma-delta with hysteresis, minimum dwell and contact delay, so a batch of closed-loop
vehicles switches exactly as one vehicle would (tested level for level against RelayBank).
`BatchPlant` holds the per-vehicle constants of the thrust law, the thrust lag and the
rate function, and steps the batch by one RK4 step from contact levels.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import fields

import numpy as np

from rov_hil.core.thrust import thrust_N_array
from rov_hil.model.dynamics import PlantParams, plant_params, rotation_elements, stack_params
from rov_hil.model.integrate import rk4_step_batch
from rov_hil.model.simulator import input_term_names
from rov_hil.model.thrusters import allocation_matrix, thrust_law
from rov_hil.model.vehicle import Vehicle


class RelayBankBatch:
    """RelayBank's proportional mode for (n_thr, N) demands; one pending contact per relay.

    A relay cannot switch again within its minimum dwell, and the contact delay is shorter
    than the dwell (a vehicle file's relays: 10 ms against 50 ms), so at most one contact
    change is ever in flight per relay: one slot replaces RelayBank's list.
    """

    def __init__(self, n_thr: int, n: int, *, min_dwell_s: float, switch_delay_s: float,
                 cycle_s: float | None = None) -> None:
        if switch_delay_s >= min_dwell_s:
            raise ValueError("the batch relay bank needs a switch delay shorter than the minimum dwell")
        self.min_dwell_s = float(min_dwell_s)
        self.switch_delay_s = float(switch_delay_s)
        self.cycle_s = cycle_s if cycle_s is not None else 4.0 * max(min_dwell_s, 1e-3)
        self.h = self.cycle_s / 8.0
        shape = (n_thr, n)
        self.level = np.zeros(shape)
        self.last_switch_s = np.full(shape, -np.inf)
        self.error_s = np.zeros(shape)
        self.last_update_s = np.full(shape, np.nan)
        self.pending_t_s = np.full(shape, np.inf)
        self.pending_level = np.zeros(shape)
        self.contact = np.zeros(shape)
        self.switches = np.zeros(shape, dtype=np.int64)

    def take(self, index: np.ndarray) -> None:
        """Keep only vehicles `index` (columns), e.g. to drop the ones that have finished."""
        for name in ("level", "last_switch_s", "error_s", "last_update_s", "pending_t_s", "pending_level",
                     "contact", "switches"):
            setattr(self, name, getattr(self, name)[:, index])

    def _switch(self, t_s: float, target: np.ndarray, allowed: np.ndarray) -> None:
        change = allowed & (target != self.level)
        if not change.any():
            return
        self.level = np.where(change, target, self.level)
        self.last_switch_s = np.where(change, t_s, self.last_switch_s)
        self.switches += change
        self.pending_t_s = np.where(change, t_s + self.switch_delay_s, self.pending_t_s)
        self.pending_level = np.where(change, target, self.pending_level)

    def command(self, t_s: float, demands: np.ndarray) -> np.ndarray:
        """Demands (n_thr, N) in [-1, 1] at t_s -> commanded levels (RelayBank.command)."""
        d = np.clip(np.nan_to_num(demands, nan=0.0, posinf=0.0, neginf=0.0), -1.0, 1.0)
        seen = ~np.isnan(self.last_update_s)
        dt = np.maximum(t_s - np.where(seen, self.last_update_s, t_s), 0.0)
        self.error_s += (d - self.level) * dt
        self.last_update_s[...] = t_s
        free = t_s - self.last_switch_s + 1e-12 >= self.min_dwell_s
        lo, hi = np.floor(d), np.ceil(d)
        whole = lo == hi
        h = self.h
        # the error is reset / clamped only where the relay may switch (as RelayBank, which
        # skips the whole law during the dwell)
        self.error_s = np.where(free & whole, 0.0, self.error_s)
        self.error_s = np.where(free & ~whole, np.clip(self.error_s, -2.0 * h, 2.0 * h), self.error_s)
        lv = self.level
        outside = (lv != lo) & (lv != hi)
        nearer = np.where(np.abs(d - lo) <= np.abs(d - hi), lo, hi)
        target = np.where(outside, nearer,
                          np.where((lv == hi) & (self.error_s < -h), lo,
                                   np.where((lv == lo) & (self.error_s > h), hi, lv)))
        target = np.where(whole, lo, target)
        self._switch(t_s, target, free)
        return self.level

    def force(self, t_s: float, levels: np.ndarray) -> np.ndarray:
        """Set levels directly (a programme or a replayed log), as RelayBank.force."""
        self._switch(t_s, np.asarray(levels, dtype=float), np.ones(self.level.shape, dtype=bool))
        self.last_update_s[...] = t_s
        return self.level

    def contacts(self, t_s: float) -> np.ndarray:
        """Contact levels by t_s (the commanded level once the delay has passed)."""
        arrived = self.pending_t_s <= t_s + 1e-12
        if arrived.any():
            self.contact = np.where(arrived, self.pending_level, self.contact)
            self.pending_t_s = np.where(arrived, np.inf, self.pending_t_s)
        return self.contact


def take_params(p: PlantParams, index: np.ndarray) -> PlantParams:
    """Columns `index` of a stacked PlantParams (flags stay as they are)."""
    out = {}
    for f in fields(PlantParams):
        val = getattr(p, f.name)
        if f.name in ("lin", "quad"):
            out[f.name] = tuple(np.broadcast_to(np.asarray(c, dtype=float), (len(index),)) if np.ndim(c) == 0
                                else np.asarray(c)[index] for c in val)
        elif f.name.startswith("has_"):
            out[f.name] = val
        else:
            out[f.name] = (np.full(len(index), float(val)) if np.ndim(val) == 0 else np.asarray(val)[index])
    return PlantParams(**out)


class BatchPlant:
    """N vehicles (parameter sets sharing one thruster layout) behind their relays.

    step(x, contacts, dt_s) applies contacts x supply voltage through each vehicle's thrust
    law and thrust lag (the step's force is the lag's exact mean, as Simulator.step), the
    allocation, and one RK4 step.
    """

    def __init__(self, vehicles: Vehicle | Sequence[Vehicle], n: int | None = None) -> None:
        if isinstance(vehicles, Vehicle):
            if n is None:
                raise ValueError("a batch of one vehicle type needs n")
            vehicle_list, inverse = [vehicles], np.zeros(n, dtype=int)
        else:
            given = list(vehicles)
            slot: dict[int, int] = {}
            vehicle_list = []
            for v in given:
                if id(v) not in slot:
                    slot[id(v)] = len(vehicle_list)
                    vehicle_list.append(v)
            inverse = np.array([slot[id(v)] for v in given], dtype=int)
        self.n = len(inverse)
        self.alloc = allocation_matrix(vehicle_list[0])
        for v in vehicle_list[1:]:
            if not np.allclose(allocation_matrix(v), self.alloc):
                raise ValueError("a batch must share one thruster layout")
        named = [input_term_names(v) for v in vehicle_list]
        if any(named):
            # their force depends on time, supply sag and contacts per step: simulate_batch's inputs
            raise ValueError(f"[effects.extra_force] input terms ({', '.join(sorted({t for n in named for t in n}))}) "
                             "are not flown by the closed-loop batch; use a vehicle without them")
        self.params = take_params(stack_params([plant_params(v) for v in vehicle_list]), inverse)
        laws = [thrust_law(v) for v in vehicle_list]
        self.k = np.array([law.k_N_per_V for law in laws])[inverse][None, :]
        self.dead = np.array([law.deadband_V for law in laws])[inverse][None, :]
        self.ratio = np.array([law.reverse_ratio for law in laws])[inverse][None, :]
        self.gains = np.array([law.gains for law in laws])[inverse].T
        self.supply_V = np.array([v.supply_V for v in vehicle_list])[inverse][None, :]
        self.lag_tc_s = np.array([v.effects.get("thruster_lag", "time_constant_s") for v in vehicle_list])[inverse]
        self.min_dwell_s = max(v.min_dwell_s for v in vehicle_list)
        self.switch_delay_s = max(v.switch_delay_s for v in vehicle_list)
        self.thrust_N = np.zeros((self.alloc.shape[1], self.n))
        self._factors: tuple[float, np.ndarray, np.ndarray] | None = None

    def take(self, index: np.ndarray) -> None:
        """Keep only vehicles `index`."""
        self.params = take_params(self.params, index)
        for name in ("k", "dead", "ratio", "gains", "supply_V", "thrust_N"):
            setattr(self, name, getattr(self, name)[:, index])
        self.lag_tc_s = self.lag_tc_s[index]
        self.n = len(index)
        self._factors = None
        self.__dict__.pop("_kernel_pack", None)  # the compiled kernel's packed constants

    def _lag_factors(self, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        if self._factors is None or self._factors[0] != dt_s:
            tc = self.lag_tc_s
            safe = np.where(tc > 0, tc, 1.0)
            decay = np.where(tc > 0, np.exp(-dt_s / safe), 0.0)
            mean_gain = np.where(tc > 0, safe / dt_s * (1.0 - decay), 0.0)
            self._factors = (dt_s, decay[None, :], mean_gain[None, :])
        return self._factors[1], self._factors[2]

    def thrust_from_volts(self, volts: np.ndarray) -> np.ndarray:
        """Thrust target (n_thr, N) [N] for terminal voltages (n_thr, N) [V]."""
        return thrust_N_array(volts, self.k, self.dead, self.ratio, self.gains)

    def step(self, x: np.ndarray, contacts: np.ndarray, dt_s: float) -> np.ndarray:
        """One step from contact levels (n_thr, N) in {-1, 0, 1}: new state (13, N)."""
        return self.step_volts(x, contacts * self.supply_V, dt_s)

    def step_volts(self, x: np.ndarray, volts: np.ndarray, dt_s: float) -> np.ndarray:
        decay, mean_gain = self._lag_factors(dt_s)
        target = self.thrust_from_volts(volts)
        step_thrust = target + (self.thrust_N - target) * mean_gain
        self.thrust_N = target + (self.thrust_N - target) * decay
        return rk4_step_batch(x, self.alloc @ step_thrust, dt_s, self.params)


def yaw_of(x: np.ndarray) -> np.ndarray:
    """Heading [rad] of each column of a (13, N) state (zyx Euler yaw)."""
    r = rotation_elements(x[3], x[4], x[5], x[6])
    return np.arctan2(r[3], r[0])


def ned_velocity(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal velocity over ground (north, east) [m/s] of each column."""
    r00, r01, r02, r10, r11, r12, *_ = rotation_elements(x[3], x[4], x[5], x[6])
    u, v, w = x[7], x[8], x[9]
    return r00 * u + r01 * v + r02 * w, r10 * u + r11 * v + r12 * w


__all__ = ["BatchPlant", "RelayBankBatch", "ned_velocity", "take_params", "yaw_of"]
