"""Finding the missing term: sparse regression of the model's residual forces (SINDy's idea).

When no named effect of the library explains a flight, the diagnosis asks what the missing
generalised force looks like. For each degree of freedom whose velocity the flight measures,
the residual force over a short window [a, b] is

    F_res = M_dof * ( (nu(b) - nu(a)) - integral_a^b f_model(x(t), tau(t)) dt ) / (b - a)

with nu the measured body velocity (smoothed at the window's ends), f_model the model's
acceleration at the measured state and the recorded thruster inputs, and M_dof the DOF's
inertia with added mass. This is the integral ("weak") form of SINDy: no measured signal is
differentiated, so sensor noise enters only through the two ends of each window. Over the
same windows, every term of the catalogue (hil.model.force_terms: depth, body velocities,
their squares and products, sin(roll), sin(pitch), heading, time, supply sag, relay
states) is averaged, and the residual force is regressed on them by sequentially
thresholded least squares (STLSQ). The threshold is chosen on the held-out segments (the
diagnosis's own split): the fewest terms whose held-out error is within one standard error
of the best. Coefficients come with 95% intervals from a cluster (per segment) sandwich.

The terms found are a proposal: the workflow then fits them as an `[effects.extra_force]`
candidate by the same multiple-shooting replay as every library effect, and scores them on
the held-out segments.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hil.diagnose.data import FlightData
from hil.diagnose.intervals import interval_quantile
from hil.diagnose.segments import SegmentPlan, voltage_grid
from hil.diagnose.smoothing import savgol_coefficients, savgol_smooth
from hil.model.dynamics import plant_params, rates
from hil.model.force_terms import DOFS, INPUT_TERMS, N_TERMS, STATE_TERMS, TERMS, THRUSTER_TERMS, \
    coefficient_unit, input_force, input_term_values, state_term_values, words
from hil.model.thrusters import allocation_matrix, thrust_law
from hil.model.vehicle import Vehicle

GRID_DT_S = 0.02
WINDOW_S = 0.5
WINDOW_STEP_S = 0.1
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

    def rms(self, dof: str) -> float:
        return float(np.sqrt(np.mean(self.force[dof] ** 2)))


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
    level = np.where(np.abs(volts) > 0, np.sign(volts) * np.clip((np.abs(volts) - vehicle.deadband_V) / span, 0, 1), 0.0)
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


def residual_forces(data: FlightData, vehicle: Vehicle, plan: SegmentPlan,
                    gyro_bias_rad_s=(0.0, 0.0, 0.0), window_s: float = WINDOW_S,
                    step_s: float = WINDOW_STEP_S) -> ResidualForces:
    """The residual forces of `vehicle` (its effects included) over windows inside the plan's
    segments, and every catalogue term averaged over the same windows."""
    ch = data.channels
    dofs = tuple(d for d in DOFS if _VELOCITY_CHANNEL[d] in ch)
    dt = GRID_DT_S
    t0, t1 = float(plan.t0_s.min()), float(plan.t0_s.max() + plan.length_s)
    steps = int(np.floor((t1 - t0) / dt))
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
    inputs = input_term_values(t_since, vehicle.supply_V - supply, [level[:, k] for k in range(3)])
    if params.has_extra:
        extra = input_force(params.extra_coef, inputs)
        tau = tau + np.array([np.broadcast_to(e, (steps,)) for e in extra])
    f = np.array(rates(x, tau, params))[7:13]  # (6, steps) model acceleration
    # Terms at the midpoints.
    theta_mid = np.zeros((steps, N_TERMS))
    for j, val in zip(STATE_TERMS, state_term_values(STATE_TERMS, x)):
        theta_mid[:, j] = val
    for j in INPUT_TERMS:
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
    # A thruster that only ever ran one way has its on/off term equal to (plus or minus) its
    # level: the level stands for both (one of two identical columns, chosen the same way).
    for k, name in enumerate(THRUSTER_TERMS):
        lv = level[:, k]
        if np.all(lv >= -1e-9) or np.all(lv <= 1e-9):
            usable[TERMS.index(next(t for t in TERMS if t.name == f"on_{name}"))] = False
    # The supply reading's own noise (after the reader's minute-long running mean) is not a
    # sag: a term of it would only fit chance.
    usable[TERMS.index(next(t for t in TERMS if t.name == "supply_sag_V"))] &= spread[
        TERMS.index(next(t for t in TERMS if t.name == "supply_sag_V"))] > 0.02
    usable[TERMS.index(next(t for t in TERMS if t.name == "constant"))] = True
    return ResidualForces(dofs, edges[starts] + 0.5 * window_s, segs, plan.held_out[segs], force, theta, usable,
                          {d: float(v) for d, v in inertia.items()}, floor)


# -- sparse regression --------------------------------------------------------------------


@dataclass
class TermFit:
    """The terms found for one DOF: coefficients with 95% intervals, and how well they do."""

    dof: str
    terms: tuple[str, ...]
    coef: np.ndarray
    ci95: np.ndarray  # (k, 2)
    heldout_mse: float
    heldout_mse_none: float  # with no term at all
    path: list[tuple[float, tuple[str, ...], float]] = field(default_factory=list)  # threshold, support, held-out mse
    # The best support sharing no term with the chosen one (its own fit, no alternative of
    # its own): what the replay tries when the chosen terms leave the gap above the floor.
    alternative: "TermFit | None" = None

    @property
    def explained_rms(self) -> float:
        """RMS of the held-out residual force the terms explain (the DOF's unit)."""
        return float(np.sqrt(max(self.heldout_mse_none - self.heldout_mse, 0.0)))

    @property
    def explained(self) -> float:
        """Share of the held-out residual force's mean square the terms explain."""
        return 1.0 - self.heldout_mse / self.heldout_mse_none if self.heldout_mse_none > 0 else 0.0

    def table(self) -> dict[str, float]:
        return {f"{self.dof}.{t}": float(c) for t, c in zip(self.terms, self.coef)}

    def words(self) -> str:
        return words(self.table(), self.dof)[0] if self.terms else f"{self.dof}: no term"

    def with_intervals(self) -> list[str]:
        out = []
        for t, c, (lo, hi) in zip(self.terms, self.coef, self.ci95):
            out.append(f"{t} = {c:.4g} {coefficient_unit(self.dof, t)} (95% {lo:.4g} to {hi:.4g})")
        return out


def _stlsq(X: np.ndarray, y: np.ndarray, threshold: float, ridge: float = 1e-6, iters: int = 10) -> np.ndarray:
    """Sequentially thresholded least squares on standardised columns."""
    k = X.shape[1]
    active = np.ones(k, dtype=bool)
    coef = np.zeros(k)
    for _ in range(iters):
        if not active.any():
            return np.zeros(k)
        A = X[:, active]
        sol = np.linalg.solve(A.T @ A + ridge * len(y) * np.eye(A.shape[1]), A.T @ y)
        coef = np.zeros(k)
        coef[active] = sol
        small = np.abs(coef) < threshold
        if not (small & active).any():
            break
        active &= ~small
    return coef


def _ols(X: np.ndarray, y: np.ndarray) -> np.ndarray:
    if X.shape[1] == 0:
        return np.zeros(0)
    return np.linalg.lstsq(X, y, rcond=None)[0]


def _cluster_intervals(X: np.ndarray, y: np.ndarray, coef: np.ndarray, cluster: np.ndarray) -> np.ndarray:
    k = X.shape[1]
    if k == 0:
        return np.zeros((0, 2))
    e = y - X @ coef
    bread = np.linalg.pinv(X.T @ X)
    groups = np.unique(cluster)
    meat = np.zeros((k, k))
    for g in groups:
        m = cluster == g
        s = X[m].T @ e[m]
        meat += np.outer(s, s)
    G = len(groups)
    cov = bread @ meat @ bread * G / max(G - 1, 1)
    q = interval_quantile(G, k)
    sd = np.sqrt(np.clip(np.diag(cov), 0, None))
    return np.stack([coef - q * sd, coef + q * sd], axis=1)


EXHAUSTIVE = 3  # supports of up to this many terms are all tried


def _exhaustive(Zt: np.ndarray, yt: np.ndarray, Zh: np.ndarray, yh: np.ndarray,
                upto: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Every support of 1..upto columns fitted on (Zt, yt), by size: (supports (C, size),
    held-out MSE (C,), inf where the fit is not finite), all at once from the Gram matrices."""
    from itertools import combinations

    k = Zt.shape[1]
    G, b = Zt.T @ Zt, Zt.T @ yt
    Gh, bh, yy = Zh.T @ Zh, Zh.T @ yh, float(yh @ yh)
    n = len(yh)
    ridge = 1e-9 * np.trace(G) / max(k, 1)
    out = []
    for size in range(1, upto + 1):
        combos = np.array(list(combinations(range(k), size)), dtype=int).reshape(-1, size)
        if len(combos) == 0:
            continue
        Gs = G[combos[:, :, None], combos[:, None, :]] + ridge * np.eye(size)[None]
        bs = b[combos]
        try:
            c = np.linalg.solve(Gs, bs[..., None])[..., 0]
        except np.linalg.LinAlgError:
            continue
        Ghs = Gh[combos[:, :, None], combos[:, None, :]]
        sse = yy - 2.0 * np.einsum("ck,ck->c", c, bh[combos]) + np.einsum("ck,ckj,cj->c", c, Ghs, c)
        mse = np.maximum(sse / n, 0.0)
        out.append((combos, np.where(np.isfinite(mse), mse, np.inf)))
    return out


def _lowest(supports: dict[tuple[int, ...], float], groups: list[tuple[np.ndarray, np.ndarray]],
            avoid: tuple[int, ...] | None = None) -> tuple[tuple[int, ...] | None, float]:
    """The support of lowest held-out MSE, the path's (`supports`) first and then the
    exhaustive ones (_exhaustive's groups), the first of equals winning; with `avoid`, only
    non-empty supports sharing none of its columns. (None, inf) when there is none."""
    out, low = None, np.inf
    for sup, mse in supports.items():
        if mse < low and (avoid is None or (sup and not set(sup) & set(avoid))):
            out, low = sup, mse
    for combos, mse in groups:
        if avoid is not None:
            mse = np.where(np.isin(combos, avoid).any(axis=1), np.inf, mse)
        i = int(np.argmin(mse))
        if mse[i] < low:
            out, low = tuple(int(j) for j in combos[i]), float(mse[i])
    return out, low


def sparse_terms(rf: ResidualForces, dof: str, max_terms: int = 4, allowed: np.ndarray | None = None) -> TermFit:
    """STLSQ of one DOF's residual force over the catalogue; the threshold chosen on the
    held-out windows (one-standard-error rule, fewest terms)."""
    y = rf.force[dof]
    use = rf.usable.copy() if allowed is None else rf.usable & allowed
    cols = np.nonzero(use)[0]
    train, test = ~rf.held_out, rf.held_out
    X = rf.theta[:, cols]
    scale = X[train].std(axis=0)
    const = np.array([TERMS[j].name == "constant" for j in cols])
    scale[const] = 1.0
    scale[scale < 1e-12] = 1.0
    Z = X / scale
    base = np.mean(y[test] ** 2)
    full = _ols(Z[train], y[train])
    top = float(np.max(np.abs(full))) if len(full) else 0.0
    supports: dict[tuple[int, ...], float] = {(): base}
    path = []
    seg = rf.segment
    for thr in np.geomspace(max(top, 1e-9) * 1e-3, max(top, 1e-9) * 1.01, 40):
        c = _stlsq(Z[train], y[train], thr)
        sup = tuple(int(i) for i in np.nonzero(c)[0])
        if len(sup) > max_terms or sup in supports:
            continue
        sol = _ols(Z[train][:, list(sup)], y[train])
        err = y[test] - Z[test][:, list(sup)] @ sol
        supports[sup] = float(np.mean(err ** 2))
        path.append((float(thr), tuple(TERMS[cols[i]].name for i in sup), supports[sup]))
    # Every support of up to EXHAUSTIVE terms too (closed form from the Gram matrices, all at
    # once): STLSQ and forward selection follow the strongest correlate (on a sinking vehicle
    # the heave speed w, which the missing force drives) and may never visit the right pair.
    # A support the path scored keeps the path's score; of the thousands of others only those
    # within one standard error of the best can be chosen, so only those become tuples.
    groups = _exhaustive(Z[train], y[train], Z[test], y[test], min(EXHAUSTIVE, max_terms))
    for combos, mse in groups:
        for sup in supports:
            if len(sup) == combos.shape[1]:
                mse[np.all(combos == np.array(sup), axis=1)] = np.inf

    # Held-out error per segment, for the standard error of the best.
    def per_segment(sup):
        sol = _ols(Z[train][:, list(sup)], y[train]) if sup else np.zeros(0)
        err = y[test] - (Z[test][:, list(sup)] @ sol if sup else 0.0)
        s = seg[test]
        u = np.unique(s)
        return np.array([np.mean(err[s == g] ** 2) for g in u])

    best, best_mse = _lowest(supports, groups)
    per = per_segment(best)
    se = float(np.std(per, ddof=1) / np.sqrt(len(per))) if len(per) > 1 else 0.0
    bound = best_mse + se
    for combos, mse in groups:
        for i in np.nonzero(mse <= bound)[0]:
            sup = tuple(int(j) for j in combos[i])
            if sup not in supports:
                supports[sup] = float(mse[i])
                path.append((float("nan"), tuple(TERMS[cols[j]].name for j in sup), supports[sup]))
    ok = [s for s in supports if supports[s] <= bound]
    chosen = min(ok, key=lambda s: (len(s), supports[s]))
    # The best support with none of the chosen terms: on a vehicle whose residual force
    # follows depth while it runs away in heave, w|w| can beat depth on the windows and lose
    # on the replay (the windows see the force, the replay its consequences).
    alt, alt_mse = _lowest(supports, groups, avoid=chosen) if chosen else (None, np.inf)

    def term_fit(sup, mse, alternative=None, record=()) -> TermFit:
        # Final coefficients on every window (train and held out), in the terms' own units.
        Xs = X[:, list(sup)]
        coef = _ols(Xs, y)
        return TermFit(dof, tuple(TERMS[cols[i]].name for i in sup), coef, _cluster_intervals(Xs, y, coef, seg),
                       mse, base, list(record), alternative)

    alternative = term_fit(alt, alt_mse) if alt is not None else None
    return term_fit(chosen, supports[chosen], alternative, path)


def find_terms(rf: ResidualForces, max_terms: int = 4) -> dict[str, TermFit]:
    """The sparse fit of every measured DOF's residual force."""
    return {dof: sparse_terms(rf, dof, max_terms) for dof in rf.dofs}


__all__ = ["ResidualForces", "TermFit", "find_terms", "residual_forces", "sparse_terms", "THRUSTER_TERMS"]
