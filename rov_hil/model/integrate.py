"""Integrators: fixed-step RK4 for real time and batches, solve_ivp for reference runs."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from rov_hil.model.dynamics import PlantParams, normalise_quaternion, rates


def rk4_step(
    x: Sequence[float], tau: Sequence[float], dt_s: float, p: PlantParams, tau_disturbance=None
) -> list[float]:
    """One RK4 step of a single vehicle on Python floats; quaternion renormalised."""
    h2 = 0.5 * dt_s
    k1 = rates(x, tau, p, tau_disturbance)
    k2 = rates([a + h2 * b for a, b in zip(x, k1)], tau, p, tau_disturbance)
    k3 = rates([a + h2 * b for a, b in zip(x, k2)], tau, p, tau_disturbance)
    k4 = rates([a + dt_s * b for a, b in zip(x, k3)], tau, p, tau_disturbance)
    h6 = dt_s / 6.0
    out = [a + h6 * (b1 + 2.0 * (b2 + b3) + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)]
    return normalise_quaternion(out)


def rk4_step_batch(x: np.ndarray, tau: np.ndarray, dt_s: float, p: PlantParams, tau_disturbance=None) -> np.ndarray:
    """One RK4 step of N vehicles: x (13, N), tau (6, N) -> new (13, N)."""
    h2 = 0.5 * dt_s
    k1 = np.array(rates(x, tau, p, tau_disturbance))
    k2 = np.array(rates(x + h2 * k1, tau, p, tau_disturbance))
    k3 = np.array(rates(x + h2 * k2, tau, p, tau_disturbance))
    k4 = np.array(rates(x + dt_s * k3, tau, p, tau_disturbance))
    k2 += k3
    k2 *= 2.0
    k1 += k2
    k1 += k4
    out = x + (dt_s / 6.0) * k1
    q = out[3:7]
    q /= np.sqrt(np.einsum("ij,ij->j", q, q))
    return out


def simulate_reference(
    x0: np.ndarray,
    tau_of_t: Callable[[float], np.ndarray],
    t_end_s: float,
    p: PlantParams,
    *,
    t_eval: np.ndarray | None = None,
    rtol: float = 1e-10,
    atol: float = 1e-12,
    breakpoints: Sequence[float] = (),
) -> tuple[np.ndarray, np.ndarray]:
    """Accurate reference trajectory by scipy's solve_ivp (DOP853); returns (t, x[13, len(t)]).

    The input is piecewise constant, so integration restarts at each breakpoint rather than
    stepping blindly across a discontinuity.
    """
    from scipy.integrate import solve_ivp  # here, not at import: it costs ~1 s of start-up

    edges = [0.0] + sorted(b for b in breakpoints if 0.0 < b < t_end_s) + [t_end_s]
    ts, xs = [], []
    state = np.asarray(x0, dtype=float)
    for a, b in zip(edges[:-1], edges[1:]):
        tau = np.asarray(tau_of_t(0.5 * (a + b)), dtype=float)
        sel = None if t_eval is None else t_eval[(t_eval >= a) & ((t_eval < b) | (b == t_end_s) & (t_eval <= b))]
        sol = solve_ivp(
            lambda t, y, tau=tau: np.array(rates(tuple(y), tuple(tau), p)),
            (a, b),
            state,
            method="DOP853",
            rtol=rtol,
            atol=atol,
            dense_output=sel is not None,
        )
        if not sol.success:
            raise RuntimeError(f"reference integration failed: {sol.message}")
        if sel is None:
            ts.append(sol.t)
            xs.append(sol.y)
        else:
            ts.append(sel)
            xs.append(sol.sol(sel) if len(sel) else np.empty((len(state), 0)))
        state = sol.y[:, -1].copy()
        state[3:7] /= np.linalg.norm(state[3:7])
    return np.concatenate(ts), np.concatenate(xs, axis=1)
