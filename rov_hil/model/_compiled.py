"""The compiled loops of the batch model (numba through rov_hil.core.jit, or plain Python where
numba is missing): one RK4 step of a vehicle in a batch's state columns, the diagnosis's
replay plant (terminal voltages -> thrust -> RK4) and its sample interpolation.

The physics is not restated: rov_hil.model.dynamics.rates is compiled as it is written (a
jitable function), given a ScalarParams (a namedtuple of PlantParams' fields, one vehicle's
values) in place of the PlantParams dataclass. The one part of the rate function that is
Python only, the extra force's per-array plan cache (dynamics._extra_state_force), has a
compiled implementation here, extra_state_force, which numba uses in its place (an
overload: numba's way to give a Python function a compiled body); it reads the same term
catalogue, checked at import.

Compiled, a kernel is kept in numba's on-disk cache (rov_hil.core.jit): a process loads it in
tenths of a second; the first one after an edit compiles it (a few seconds).
"""

from __future__ import annotations

import math

import numpy as np

from rov_hil.core.jit import HAVE_NUMBA, inlined, kernel
from rov_hil.model import dynamics, force_terms
from rov_hil.model.batch_kernel import _FIELDS, _SCALARS, ScalarParams
from rov_hil.model.thrusters import lagged

# The state terms of [effects.extra_force] in the catalogue's order (force_terms.TERMS), as
# force_terms.state_term_values computes them; checked against the catalogue at import.
_STATE_TERM_NAMES = (
    "constant", "depth_m", "u_m_s", "v_m_s", "w_m_s", "p_rad_s", "q_rad_s", "r_rad_s",
    "u_abs_u", "v_abs_v", "w_abs_w", "p_abs_p", "q_abs_q", "r_abs_r", "u2", "v2", "w2", "p2", "q2", "r2",
    "u_v", "u_w", "u_p", "u_q", "u_r", "v_w", "v_p", "v_q", "v_r", "w_p", "w_q", "w_r", "p_q", "p_r", "q_r",
    "sin_roll", "sin_pitch", "sin_heading", "cos_heading")
if tuple(force_terms.TERMS[j].name for j in force_terms.STATE_TERMS) != _STATE_TERM_NAMES:
    raise ImportError("rov_hil.model._compiled: the extra_force state terms no longer match force_terms' catalogue")
_STATE_TERM_INDEX = tuple(force_terms.STATE_TERMS)


@inlined
def state_terms(x):
    """The values of every state term at state x, in _STATE_TERM_NAMES' order."""
    n, e, d, qw, qx, qy, qz, u, v, w, p, q, r = x
    r20 = 2.0 * (qx * qz - qw * qy)
    c2 = 1.0 - r20 * r20
    cp = math.sqrt(c2 if c2 > 1e-12 else 1e-12)
    return (
        1.0,
        d,
        u,
        v,
        w,
        p,
        q,
        r,
        u * abs(u),
        v * abs(v),
        w * abs(w),
        p * abs(p),
        q * abs(q),
        r * abs(r),
        u * u,
        v * v,
        w * w,
        p * p,
        q * q,
        r * r,
        u * v,
        u * w,
        u * p,
        u * q,
        u * r,
        v * w,
        v * p,
        v * q,
        v * r,
        w * p,
        w * q,
        w * r,
        p * q,
        p * r,
        q * r,
        2.0 * (qy * qz + qw * qx) / cp,
        -r20,
        2.0 * (qx * qy + qw * qz) / cp,
        (1.0 - 2.0 * (qy * qy + qz * qz)) / cp,
    )


def extra_state_force(x, coef, f):
    """dynamics._extra_state_force compiled (its overload below compiles this, a plain
    function as numba's overload wants it, called by the rate function): f plus coef[dof, term] x term, the terms in the
    catalogue's order as numpy adds them. Six scalar accumulators, not a loop over an array
    of DOFs: an array here would be allocated inside the loop across vehicles that LLVM
    vectorises."""
    vals = state_terms(x)
    f0, f1, f2, f3, f4, f5 = f
    for jj in range(len(_STATE_TERM_INDEX)):
        j = _STATE_TERM_INDEX[jj]
        val = vals[jj]
        if coef[0, j] != 0.0:
            f0 = f0 + coef[0, j] * val
        if coef[1, j] != 0.0:
            f1 = f1 + coef[1, j] * val
        if coef[2, j] != 0.0:
            f2 = f2 + coef[2, j] * val
        if coef[3, j] != 0.0:
            f3 = f3 + coef[3, j] * val
        if coef[4, j] != 0.0:
            f4 = f4 + coef[4, j] * val
        if coef[5, j] != 0.0:
            f5 = f5 + coef[5, j] * val
    return (f0, f1, f2, f3, f4, f5)


_NS = len(_SCALARS)
_IX = {name: i for i, name in enumerate(_SCALARS)}
_I = tuple(
    _IX[n]
    for n in (
        "m1",
        "m2",
        "m3",
        "j4",
        "j5",
        "j6",
        "a1",
        "a2",
        "a3",
        "w_minus_b_N",
        "hx",
        "hy",
        "hz",
        "current_n",
        "current_e",
        "current_d",
        "tether_c",
        "anchor_n",
        "anchor_e",
    )
)
assert "extra_coef" in _FIELDS  # ScalarParams below is built field by field in this order

if HAVE_NUMBA:
    from numba.core import types
    from numba.extending import overload

    @overload(dynamics._extra_state_force, jit_options={"error_model": "numpy"})
    def _compiled_extra_state_force(x, coef, f):
        if isinstance(coef, types.NoneType):  # a batch without the effect: nothing to add
            return lambda x, coef, f: f
        return extra_state_force


rates = inlined(dynamics.rates)  # the rate function as written, compiled into each RK4 stage


@inlined
def thrust_step(c, j, volts, k, dead, ratio, gains, decay, mean_gain, thrust):
    """Thruster c of vehicle j at terminal voltage `volts`: the step-mean force (the lag's
    exact mean over the step), and the lag's end-of-step state in thrust[c, j].

    Written as plain selects: the same numbers as sign(v) k excess gains (x ratio reversed),
    but a chained conditional expression and min/max here made the loop 25x slower."""
    excess = abs(volts) - dead[j]
    excess = excess if excess > 0.0 else 0.0
    target_N = k[j] * excess * gains[c, j]
    target_N = target_N if volts > 0.0 else (-target_N * ratio[j] if volts < 0.0 else 0.0)
    step_N, thrust[c, j] = lagged(thrust[c, j], target_N, decay[j], mean_gain[j])
    return step_N


@inlined
def params_column(PT, coef, j, has_current, has_tether, has_extra):
    """Vehicle j's ScalarParams from column j of the pack (PT = batch_kernel.pack(...)) and
    its extra_force coefficients (None: no vehicle of the batch has the effect, and the
    compiled rate function has no extra force to add), for the loops across vehicles."""
    I, ns = _I, _NS  # noqa: E741 (I: the field index, as in the kernels)
    return ScalarParams(
        PT[I[0], j],
        PT[I[1], j],
        PT[I[2], j],
        PT[I[3], j],
        PT[I[4], j],
        PT[I[5], j],
        PT[I[6], j],
        PT[I[7], j],
        PT[I[8], j],
        (PT[ns, j], PT[ns + 1, j], PT[ns + 2, j], PT[ns + 3, j], PT[ns + 4, j], PT[ns + 5, j]),
        (PT[ns + 6, j], PT[ns + 7, j], PT[ns + 8, j], PT[ns + 9, j], PT[ns + 10, j], PT[ns + 11, j]),
        PT[I[9], j],
        PT[I[10], j],
        PT[I[11], j],
        PT[I[12], j],
        PT[I[13], j],
        PT[I[14], j],
        PT[I[15], j],
        PT[I[16], j],
        PT[I[17], j],
        PT[I[18], j],
        coef,
        has_current,
        has_tether,
        has_extra,
    )


@inlined
def rk4_into(Y, X, j, tau, p, dt):
    """One RK4 step of vehicle j from column j of X (13, N) into column j of Y (not X): the
    arithmetic of rk4_step, in its order, on tuples. A loop across vehicles around it
    vectorises (four vehicles at a time on AVX2) because it only reads X and writes Y, each
    row written once: written in place, or with a loop over the rows, it does not."""
    xs = (X[0, j], X[1, j], X[2, j], X[3, j], X[4, j], X[5, j], X[6, j], X[7, j], X[8, j], X[9, j], X[10, j],
          X[11, j], X[12, j])
    k1 = rates(xs, tau, p)
    k2 = rates(_axpy13(xs, 0.5 * dt, k1), tau, p)
    k3 = rates(_axpy13(xs, 0.5 * dt, k2), tau, p)
    k4 = rates(_axpy13(xs, dt, k3), tau, p)
    h6 = dt / 6.0
    qw = xs[3] + h6 * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3])
    qx = xs[4] + h6 * (k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4])
    qy = xs[5] + h6 * (k1[5] + 2.0 * (k2[5] + k3[5]) + k4[5])
    qz = xs[6] + h6 * (k1[6] + 2.0 * (k2[6] + k3[6]) + k4[6])
    qn = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    Y[0, j] = xs[0] + h6 * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0])
    Y[1, j] = xs[1] + h6 * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1])
    Y[2, j] = xs[2] + h6 * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2])
    Y[3, j] = qw / qn
    Y[4, j] = qx / qn
    Y[5, j] = qy / qn
    Y[6, j] = qz / qn
    Y[7, j] = xs[7] + h6 * (k1[7] + 2.0 * (k2[7] + k3[7]) + k4[7])
    Y[8, j] = xs[8] + h6 * (k1[8] + 2.0 * (k2[8] + k3[8]) + k4[8])
    Y[9, j] = xs[9] + h6 * (k1[9] + 2.0 * (k2[9] + k3[9]) + k4[9])
    Y[10, j] = xs[10] + h6 * (k1[10] + 2.0 * (k2[10] + k3[10]) + k4[10])
    Y[11, j] = xs[11] + h6 * (k1[11] + 2.0 * (k2[11] + k3[11]) + k4[11])
    Y[12, j] = xs[12] + h6 * (k1[12] + 2.0 * (k2[12] + k3[12]) + k4[12])


@inlined
def _axpy13(x, h, k):
    """x + h k on 13-tuples (a tuple, not an array: the loop over vehicles stays in registers)."""
    return (
        x[0] + h * k[0],
        x[1] + h * k[1],
        x[2] + h * k[2],
        x[3] + h * k[3],
        x[4] + h * k[4],
        x[5] + h * k[5],
        x[6] + h * k[6],
        x[7] + h * k[7],
        x[8] + h * k[8],
        x[9] + h * k[9],
        x[10] + h * k[10],
        x[11] + h * k[11],
        x[12] + h * k[12],
    )


@kernel
def rk4_batch(Y, X, PT, CO, tau, current, tether, dt):
    """One RK4 step of every vehicle from X into Y (13, N) with its force tau (6, N). The
    batch's effects come as types, so that each combination compiles its own loop with no
    branch on them: `current` and `tether` are True (some vehicle has the effect) or None,
    CO the extra force's coefficients (N, 6, terms) or None.

    A function of its own, called once a step: LLVM vectorises its loop across vehicles
    (rk4_into) where, inlined in a larger loop or branching at each vehicle, it does not."""
    has_current, has_tether, has_extra = current is not None, tether is not None, CO is not None
    for j in range(X.shape[1]):
        coef = None if CO is None else CO[j]
        rk4_into(Y, X, j, (tau[0, j], tau[1, j], tau[2, j], tau[3, j], tau[4, j], tau[5, j]),
                 params_column(PT, coef, j, has_current, has_tether, has_extra), dt)


@kernel
def run_plant(
    x0,
    PT,
    CO,
    current,
    tether,
    k,
    dead,
    ratio,
    gains,
    decay,
    mean_gain,
    alloc,
    thrust,
    volts,
    tau_in,
    has_input,
    dt,
    out,
):
    """Terminal voltages (steps, n_thr, N) -> thrust -> RK4 (simulator.simulate_batch):
    out[0] = x0 and out[s + 1] the state after step s; thrust (n_thr, N) is the lag's state,
    updated in place. PT is the pack (fields, N); CO, current and tether the batch's effects
    as rk4_batch takes them; tau_in (steps, 6, N) the input terms' force when has_input.

    Each step is two loops across vehicles: the thrust law and its lag into tau (branchy,
    scalar), then RK4 from out[s] into out[s + 1], which vectorises (rk4_into)."""
    n = x0.shape[1]
    steps = volts.shape[0]
    nthr = alloc.shape[1]
    tau = np.empty((6, n))
    out[0] = x0
    for s in range(steps):
        for j in range(n):
            t0 = t1 = t2 = t3 = t4 = t5 = 0.0
            for c in range(nthr):
                f = thrust_step(c, j, volts[s, c, j], k, dead, ratio, gains, decay, mean_gain, thrust)
                t0 += alloc[0, c] * f
                t1 += alloc[1, c] * f
                t2 += alloc[2, c] * f
                t3 += alloc[3, c] * f
                t4 += alloc[4, c] * f
                t5 += alloc[5, c] * f
            if has_input:
                t0 += tau_in[s, 0, j]
                t1 += tau_in[s, 1, j]
                t2 += tau_in[s, 2, j]
                t3 += tau_in[s, 3, j]
                t4 += tau_in[s, 4, j]
                t5 += tau_in[s, 5, j]
            tau[0, j], tau[1, j], tau[2, j], tau[3, j], tau[4, j], tau[5, j] = t0, t1, t2, t3, t4, t5
        rk4_batch(out[s + 1], out[s], PT, CO, tau, current, tether, dt)
    return out


@kernel
def sample_states(traj, rows, S, seg, step, frac, K, out):
    """Linear interpolation of state rows `rows` between steps at each sample, for K variants
    of S segments (diagnose.sampling.residual_rows): out[r, k, m] from column k * S + seg[m]."""
    last = traj.shape[0] - 1
    M = seg.shape[0]
    for k in range(K):
        for m in range(M):
            col = k * S + seg[m]
            i0 = step[m]
            i1 = min(i0 + 1, last)
            f = frac[m]
            for r in range(rows.shape[0]):
                j = rows[r]
                out[r, k, m] = traj[i0, j, col] * (1.0 - f) + traj[i1, j, col] * f
    return out
