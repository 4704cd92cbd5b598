"""Compiled kernels for the batch model (numba): the campaign's chain (relays -> contacts ->
thrust -> RK4) and the diagnosis's replay plant (voltages -> thrust -> RK4).

numba is a dependency; where it cannot be installed everything runs on numpy (BatchPlant,
RelayBankBatch, simulate_batch's loop) and nothing changes but the speed. The kernels
themselves are in _compiled.py, cached on disk. The kernel does not restate the
physics: it compiles rov_hil.model.dynamics.rates itself (the same source, given a namedtuple of
the same fields in place of the PlantParams dataclass). What is restated, on scalars, is
the relay bank's time-proportioning law and the thrust law with its lag; tests hold them
to RelayBank and BatchPlant step for step.

Vehicles carrying the generic extra_force effect are not compiled here (its terms are numpy
code); `supported()` says so and the caller stays on numpy.
"""

from __future__ import annotations

import importlib.util
from collections import namedtuple
from dataclasses import fields

import numpy as np

from rov_hil.model.dynamics import PlantParams

_FIELDS = [f.name for f in fields(PlantParams)]
ScalarParams = namedtuple("ScalarParams", _FIELDS)
# Scalar fields packed per vehicle into one row of a float array (lin/quad as 6 each).
_SCALARS = [n for n in _FIELDS if n not in ("lin", "quad", "extra_coef") and not n.startswith("has_")]


def available() -> bool:
    return importlib.util.find_spec("numba") is not None


def supported(params: PlantParams, kernel: str = "chain") -> str | None:
    """None when the kernel ("chain": the campaign's relays-to-RK4 chain; "plant": the
    replays' voltages-to-RK4 plant) can run these parameters, else why not (one line)."""
    if not available():
        return "numba is not installed (pip install numba)"
    if kernel == "chain" and getattr(params, "has_extra", False):
        return "the extra_force effect runs on numpy only in the relay chain"
    return None


def pack(params: PlantParams, n: int) -> np.ndarray:
    """(k, n): the scalar fields then lin (6) and quad (6), a row each, a column per vehicle
    (the kernels' loops run across vehicles, so a field's values lie side by side)."""
    rows = [np.broadcast_to(np.asarray(getattr(params, f), dtype=float), (n,)) for f in _SCALARS]
    rows += [np.broadcast_to(np.asarray(c, dtype=float), (n,)) for c in params.lin]
    rows += [np.broadcast_to(np.asarray(c, dtype=float), (n,)) for c in params.quad]
    return np.ascontiguousarray(np.vstack(rows))


def kernel():
    """The compiled chain (relays -> thrust -> RK4): loaded from numba's on-disk cache, or
    compiled on first use (about 4 s) and stored."""
    from rov_hil.model import _compiled

    return _compiled.run_chain


def plant_kernel():
    """The compiled plant (terminal voltages -> thrust -> RK4), cached as kernel()."""
    from rov_hil.model import _compiled

    return _compiled.run_plant


def sampler():
    """The compiled sample interpolator of the diagnosis's replays (state rows between steps
    at each sample), or None without numba (sampling.residual_rows then interpolates on numpy)."""
    if not available():
        return None
    from rov_hil.model import _compiled

    return _compiled.sample_states


def run_plant(params: PlantParams, x0: np.ndarray, voltages_V: np.ndarray, dt_s: float, k: np.ndarray,
              dead: np.ndarray, ratio: np.ndarray, gains: np.ndarray, decay: np.ndarray, mean_gain: np.ndarray,
              alloc: np.ndarray, thrust_N: np.ndarray, tau_in: np.ndarray | None = None) -> np.ndarray:
    """simulator.simulate_batch's loop, compiled: x0 (13, N), voltages (steps, n_thr, N) ->
    states (steps + 1, 13, N). The per-vehicle constants are simulate_batch's (N,) rows (or
    (n_thr, N) for the gains); thrust_N (n_thr, N), the lag's state, is stepped in place;
    tau_in (steps, 6, N): the extra_force input terms' force, added to the thrusters'."""
    why = supported(params, "plant")
    if why is not None:
        raise RuntimeError(f"the compiled kernel cannot run this batch: {why}")
    n = x0.shape[1]
    row = lambda a: np.ascontiguousarray(np.broadcast_to(np.ravel(a), (n,)), dtype=float)  # noqa: E731
    out = np.empty((voltages_V.shape[0] + 1, 13, n))
    if params.has_extra:
        coef = np.ascontiguousarray(np.broadcast_to(params.extra_coef, (n, *np.shape(params.extra_coef)[-2:])),
                                    dtype=float)
    else:
        coef = np.zeros((1, 6, np.shape(params.extra_coef)[-1]))
    has_input = tau_in is not None
    tau_in = np.ascontiguousarray(tau_in, dtype=float) if has_input else np.zeros((0, 6, n))
    return plant_kernel()(np.ascontiguousarray(x0, dtype=float), pack(params, n), coef,
                          bool(params.has_current), bool(params.has_tether), bool(params.has_extra),
                          row(k), row(dead), row(ratio),
                          np.ascontiguousarray(np.broadcast_to(gains, (alloc.shape[1], n)), dtype=float),
                          row(decay), row(mean_gain), np.ascontiguousarray(alloc, dtype=float), thrust_N,
                          np.ascontiguousarray(voltages_V, dtype=float), tau_in, has_input, float(dt_s), out)


def run_chain(plant, relays, x: np.ndarray, demands: np.ndarray, step0: int, dt_s: float, steps: int) -> np.ndarray:
    """Advance a BatchPlant behind its RelayBankBatch by `steps` steps at held demands, from
    step number step0 (time step0 x dt_s), in place of steps x (relays.command,
    relays.contacts, plant.step); returns the new state."""
    why = supported(plant.params)
    if why is not None:
        raise RuntimeError(f"the compiled kernel cannot run this batch: {why}")
    n = x.shape[1]
    decay, mean_gain = plant._lag_factors(dt_s)
    # the per-vehicle constants, packed once per batch composition (BatchPlant.take resets it)
    key = (id(plant.params), dt_s)
    cache = getattr(plant, "_kernel_pack", None)
    if cache is None or cache[0] != key:
        f = lambda a: np.ascontiguousarray(np.broadcast_to(a, (n,)), dtype=float)  # noqa: E731
        cache = (
            key,
            (
                pack(plant.params, n),
                bool(plant.params.has_current),
                bool(plant.params.has_tether),
                f(plant.k[0]),
                f(plant.dead[0]),
                f(plant.ratio[0]),
                np.ascontiguousarray(plant.gains, dtype=float),
                f(plant.supply_V[0]),
                f(decay[0]),
                f(mean_gain[0]),
                np.ascontiguousarray(plant.alloc, dtype=float),
            ),
        )
        plant._kernel_pack = cache
    for name in ("level", "last_switch_s", "error_s", "last_update_s", "pending_t_s", "pending_level", "contact"):
        arr = getattr(relays, name)
        if not (arr.flags.c_contiguous and arr.dtype == np.float64):
            setattr(relays, name, np.ascontiguousarray(arr, dtype=float))
    relays.switches = np.ascontiguousarray(relays.switches, dtype=np.int64)
    plant.thrust_N = np.ascontiguousarray(plant.thrust_N, dtype=float)
    x = np.array(x, dtype=float, order="C")  # a copy: the kernel steps it in place
    return kernel()(
        x,
        *cache[1],
        plant.thrust_N,
        relays.level,
        relays.last_switch_s,
        relays.error_s,
        relays.last_update_s,
        relays.pending_t_s,
        relays.pending_level,
        relays.contact,
        relays.switches,
        np.ascontiguousarray(demands, dtype=float),
        int(step0),
        float(dt_s),
        int(steps),
        relays.min_dwell_s,
        relays.switch_delay_s,
        relays.h,
    )


__all__ = ["available", "kernel", "pack", "plant_kernel", "run_chain", "run_plant", "sampler", "supported"]
