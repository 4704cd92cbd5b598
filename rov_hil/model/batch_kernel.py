"""The door to the batch model's compiled loops (rov_hil.model._compiled): the diagnosis's
replay plant (terminal voltages -> thrust -> RK4) and its sample interpolation.

numba is a dependency; where it cannot be installed, simulate_batch and the sampling run on
numpy (available() says which) and nothing changes but the speed. The campaign's flights,
the onboard law and the relay chain with it, are rov_hil.sim.batch's.
"""

from __future__ import annotations

from collections import namedtuple
from dataclasses import fields

import numpy as np

from rov_hil.core.jit import HAVE_NUMBA, WITHOUT_NUMBA
from rov_hil.model.dynamics import PlantParams

_FIELDS = [f.name for f in fields(PlantParams)]
ScalarParams = namedtuple("ScalarParams", _FIELDS)
# Scalar fields packed per vehicle into one row of a float array (lin/quad as 6 each).
_SCALARS = [n for n in _FIELDS if n not in ("lin", "quad", "extra_coef") and not n.startswith("has_")]


def available() -> bool:
    return HAVE_NUMBA


def supported(params: PlantParams | None = None, kernel: str = "plant") -> str | None:
    """None when the compiled loops can run, else why not (one line)."""
    return None if HAVE_NUMBA else WITHOUT_NUMBA


def pack(params: PlantParams, n: int) -> np.ndarray:
    """(k, n): the scalar fields then lin (6) and quad (6), a row each, a column per vehicle
    (the kernels' loops run across vehicles, so a field's values lie side by side)."""
    rows = [np.broadcast_to(np.asarray(getattr(params, f), dtype=float), (n,)) for f in _SCALARS]
    rows += [np.broadcast_to(np.asarray(c, dtype=float), (n,)) for c in params.lin]
    rows += [np.broadcast_to(np.asarray(c, dtype=float), (n,)) for c in params.quad]
    return np.ascontiguousarray(np.vstack(rows))


def plant_kernel():
    """The compiled plant (terminal voltages -> thrust -> RK4), from numba's on-disk cache or
    compiled on first use."""
    from rov_hil.model import _compiled

    return _compiled.run_plant


def sampler():
    """The compiled sample interpolator of the diagnosis's replays (state rows between steps
    at each sample), or None without numba (sampling.residual_rows then interpolates on numpy)."""
    if not HAVE_NUMBA:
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
    coef = None
    if params.has_extra:
        coef = np.ascontiguousarray(np.broadcast_to(params.extra_coef, (n, *np.shape(params.extra_coef)[-2:])),
                                    dtype=float)
    has_input = tau_in is not None
    tau_in = np.ascontiguousarray(tau_in, dtype=float) if has_input else np.zeros((0, 6, n))
    return plant_kernel()(np.ascontiguousarray(x0, dtype=float), pack(params, n), coef,
                          True if params.has_current else None, True if params.has_tether else None,
                          row(k), row(dead), row(ratio),
                          np.ascontiguousarray(np.broadcast_to(gains, (alloc.shape[1], n)), dtype=float),
                          row(decay), row(mean_gain), np.ascontiguousarray(alloc, dtype=float), thrust_N,
                          np.ascontiguousarray(voltages_V, dtype=float), tau_in, has_input, float(dt_s), out)


__all__ = ["ScalarParams", "available", "pack", "plant_kernel", "run_plant", "sampler", "supported"]
