"""An optional compiled kernel for the batch chain (numba): relays -> contacts -> thrust -> RK4.

`pip install 'rov-hil[fast]'` brings numba; without it everything runs on numpy (BatchPlant
and RelayBankBatch) and nothing changes but the speed. The kernel does not restate the
physics: it compiles hil.model.dynamics.rates itself (the same source, given a namedtuple of
the same fields in place of the PlantParams dataclass). What is restated, on scalars, is
the relay bank's time-proportioning law and the thrust law with its lag; tests hold them
to RelayBank and BatchPlant step for step.

Vehicles carrying the generic extra_force effect, or a tether, are not compiled here (their
terms are numpy code); `supported()` says so and the caller stays on numpy.
"""

from __future__ import annotations

import importlib.util
import math
import types
from collections import namedtuple
from dataclasses import fields

import numpy as np

from hil.model import dynamics
from hil.model.dynamics import PlantParams

_FIELDS = [f.name for f in fields(PlantParams)]
ScalarParams = namedtuple("ScalarParams", _FIELDS)
# Scalar fields packed per vehicle into one row of a float array (lin/quad as 6 each).
_SCALARS = [n for n in _FIELDS if n not in ("lin", "quad", "extra_coef") and not n.startswith("has_")]
_KERNEL = None


def available() -> bool:
    return importlib.util.find_spec("numba") is not None


def supported(params: PlantParams) -> str | None:
    """None when the kernel can run these parameters, else why not (one line)."""
    if not available():
        return "numba is not installed (pip install 'rov-hil[fast]')"
    if getattr(params, "has_extra", False):
        return "the extra_force effect runs on numpy only"
    if params.has_tether:
        return "the tether_drag effect runs on numpy only"
    return None


def pack(params: PlantParams, n: int) -> np.ndarray:
    """(n, k) rows: the scalar fields then lin (6) and quad (6), per vehicle."""
    cols = [np.broadcast_to(np.asarray(getattr(params, f), dtype=float), (n,)) for f in _SCALARS]
    cols += [np.broadcast_to(np.asarray(c, dtype=float), (n,)) for c in params.lin]
    cols += [np.broadcast_to(np.asarray(c, dtype=float), (n,)) for c in params.quad]
    return np.ascontiguousarray(np.column_stack(cols))


def _build():
    import numba

    rot = numba.njit(inline="always")(dynamics.rotation_elements)

    @numba.njit(inline="always")
    def no_extra(x, coef, f):  # pragma: no cover - compiled; has_extra is refused by supported()
        return f

    g = dict(dynamics.rates.__globals__)
    g["rotation_elements"] = rot
    g["_extra_state_force"] = no_extra
    rates_src = types.FunctionType(dynamics.rates.__code__, g, "rates", dynamics.rates.__defaults__)
    rates = numba.njit(inline="always")(rates_src)
    ns = len(_SCALARS)
    idx = {name: i for i, name in enumerate(_SCALARS)}
    # positions as plain ints for the compiled constructor below
    I = tuple(idx[n] for n in ("m1", "m2", "m3", "j4", "j5", "j6", "a1", "a2", "a3", "w_minus_b_N", "hx", "hy",
                               "hz", "current_n", "current_e", "current_d", "tether_c", "anchor_n", "anchor_e"))
    has_extra_field = "extra_coef" in _FIELDS
    dummy = np.zeros((1, 1))

    if has_extra_field:
        @numba.njit(inline="always")
        def make(P, j, has_current):
            r = P[j]
            return ScalarParams(r[I[0]], r[I[1]], r[I[2]], r[I[3]], r[I[4]], r[I[5]], r[I[6]], r[I[7]], r[I[8]],
                                (r[ns], r[ns + 1], r[ns + 2], r[ns + 3], r[ns + 4], r[ns + 5]),
                                (r[ns + 6], r[ns + 7], r[ns + 8], r[ns + 9], r[ns + 10], r[ns + 11]),
                                r[I[9]], r[I[10]], r[I[11]], r[I[12]], r[I[13]], r[I[14]], r[I[15]], r[I[16]],
                                r[I[17]], r[I[18]], dummy, has_current, False, False)
    else:  # pragma: no cover - a model without the extra_force field
        @numba.njit(inline="always")
        def make(P, j, has_current):
            r = P[j]
            return ScalarParams(r[I[0]], r[I[1]], r[I[2]], r[I[3]], r[I[4]], r[I[5]], r[I[6]], r[I[7]], r[I[8]],
                                (r[ns], r[ns + 1], r[ns + 2], r[ns + 3], r[ns + 4], r[ns + 5]),
                                (r[ns + 6], r[ns + 7], r[ns + 8], r[ns + 9], r[ns + 10], r[ns + 11]),
                                r[I[9]], r[I[10]], r[I[11]], r[I[12]], r[I[13]], r[I[14]], r[I[15]], r[I[16]],
                                r[I[17]], r[I[18]], has_current, False)

    # error_model="numpy": a division is IEEE (no zero check per divide; the model divides by
    # inertias and a quaternion norm that are never zero): about 30% faster, the same numbers.
    # No fastmath: reassociation moves the relays' sigma-delta ties and so the tracks.
    @numba.njit(cache=False, fastmath=False, error_model="numpy")
    def run(x, P, has_current, k, dead, ratio, gains, supply, decay, mean_gain, alloc, thrust,
            level, last_switch, error, last_update, pend_t, pend_level, contact, switches,
            demands, step0, dt, steps, min_dwell, delay, h):
        n = x.shape[1]
        nthr = alloc.shape[1]
        xs = np.empty(13)
        xt = np.empty(13)
        acc = np.empty(13)
        tau = np.empty(6)
        step_thrust = np.empty(nthr)
        for j in range(n):
            p = make(P, j, has_current)
            for i in range(13):
                xs[i] = x[i, j]
            for s in range(steps):
                t = (step0 + s) * dt  # as the numpy loops: step index x dt (ties fall alike)
                # relays: RelayBank.command (time-proportioning), then contacts after the delay
                for c in range(nthr):
                    d = demands[c, j]
                    if not math.isfinite(d):
                        d = 0.0
                    d = min(1.0, max(-1.0, d))
                    if not math.isnan(last_update[c, j]):
                        error[c, j] += (d - level[c, j]) * max(t - last_update[c, j], 0.0)
                    last_update[c, j] = t
                    if t - last_switch[c, j] + 1e-12 >= min_dwell:
                        lo, hi = math.floor(d), math.ceil(d)
                        lv = level[c, j]
                        if lo == hi:
                            error[c, j] = 0.0
                            target = lo
                        else:
                            e = min(2.0 * h, max(-2.0 * h, error[c, j]))
                            error[c, j] = e
                            if lv != lo and lv != hi:
                                target = lo if abs(d - lo) <= abs(d - hi) else hi
                            elif lv == hi and e < -h:
                                target = lo
                            elif lv == lo and e > h:
                                target = hi
                            else:
                                target = lv
                        if target != lv:
                            level[c, j] = target
                            last_switch[c, j] = t
                            switches[c, j] += 1
                            pend_t[c, j] = t + delay
                            pend_level[c, j] = target
                    if pend_t[c, j] <= t + 1e-12:
                        contact[c, j] = pend_level[c, j]
                        pend_t[c, j] = np.inf
                    # thrust law and lag (BatchPlant.thrust_from_volts / step_volts)
                    volts = contact[c, j] * supply[j]
                    excess = max(abs(volts) - dead[j], 0.0)
                    target_N = (1.0 if volts > 0 else -1.0 if volts < 0 else 0.0) * k[j] * excess * gains[c, j]
                    if volts < 0:
                        target_N *= ratio[j]
                    step_thrust[c] = target_N + (thrust[c, j] - target_N) * mean_gain[j]
                    thrust[c, j] = target_N + (thrust[c, j] - target_N) * decay[j]
                for r_ in range(6):
                    acc_r = 0.0
                    for c in range(nthr):
                        acc_r += alloc[r_, c] * step_thrust[c]
                    tau[r_] = acc_r
                # RK4 (integrate.rk4_step_batch), the rates compiled from dynamics.rates
                k1 = rates(xs, tau, p)
                for i in range(13):
                    acc[i] = k1[i]
                    xt[i] = xs[i] + 0.5 * dt * k1[i]
                k2 = rates(xt, tau, p)
                for i in range(13):
                    acc[i] += 2.0 * k2[i]
                    xt[i] = xs[i] + 0.5 * dt * k2[i]
                k3 = rates(xt, tau, p)
                for i in range(13):
                    acc[i] += 2.0 * k3[i]
                    xt[i] = xs[i] + dt * k3[i]
                k4 = rates(xt, tau, p)
                for i in range(13):
                    xs[i] = xs[i] + (dt / 6.0) * (acc[i] + k4[i])
                qn = math.sqrt(xs[3] * xs[3] + xs[4] * xs[4] + xs[5] * xs[5] + xs[6] * xs[6])
                for i in range(3, 7):
                    xs[i] /= qn
            for i in range(13):
                x[i, j] = xs[i]
        return x

    return run


def kernel():
    """The compiled chain (compiled on first use, a few seconds)."""
    global _KERNEL
    if _KERNEL is None:
        _KERNEL = _build()
    return _KERNEL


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
        cache = (key, (pack(plant.params, n), bool(plant.params.has_current), f(plant.k[0]), f(plant.dead[0]),
                       f(plant.ratio[0]), np.ascontiguousarray(plant.gains, dtype=float), f(plant.supply_V[0]),
                       f(decay[0]), f(mean_gain[0]), np.ascontiguousarray(plant.alloc, dtype=float)))
        plant._kernel_pack = cache
    for name in ("level", "last_switch_s", "error_s", "last_update_s", "pending_t_s", "pending_level", "contact"):
        arr = getattr(relays, name)
        if not (arr.flags.c_contiguous and arr.dtype == np.float64):
            setattr(relays, name, np.ascontiguousarray(arr, dtype=float))
    relays.switches = np.ascontiguousarray(relays.switches, dtype=np.int64)
    plant.thrust_N = np.ascontiguousarray(plant.thrust_N, dtype=float)
    x = np.array(x, dtype=float, order="C")  # a copy: the kernel steps it in place
    return kernel()(x, *cache[1], plant.thrust_N,
                    relays.level, relays.last_switch_s, relays.error_s, relays.last_update_s, relays.pending_t_s,
                    relays.pending_level, relays.contact, relays.switches,
                    np.ascontiguousarray(demands, dtype=float), int(step0), float(dt_s), int(steps),
                    relays.min_dwell_s, relays.switch_delay_s, relays.h)


__all__ = ["available", "kernel", "pack", "run_chain", "supported"]
