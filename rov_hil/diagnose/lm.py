"""Levenberg-Marquardt on batch replays (the problems are in replays.py): effect parameters
plus per-segment start corrections.

Multiple shooting estimates a small correction of each segment's start state (body velocity
and yaw rate: the model's straight run is directionally unstable, so sensor noise on those
would otherwise grow into a turn within seconds) alongside the effect's parameters. The
normal equations have a block-arrow shape (effect parameters couple to everything, each
segment's corrections only to its own samples) and are solved exactly by a Schur complement.

Many fits run in lockstep: each LM is a generator that asks for evaluations, and one
`simulate_batch` call serves every fit's base run and finite-difference columns (all
segments x all candidates x (1 + parameters + corrections)), which is what makes the fits
cheap: a batch step costs little more for a thousand columns than for ten.
"""

from __future__ import annotations

from collections.abc import Generator, Sequence
from dataclasses import dataclass, field

import numpy as np

from rov_hil.diagnose.replays import Evaluation, Nuisance, Problem, Request, Rows, evaluate_many
from rov_hil.model import batch_kernel

if batch_kernel.available():
    from rov_hil.diagnose._compiled import segment_sums as _segment_sums
else:  # numpy's bincounts below: the same sums, slower
    _segment_sums = None


@dataclass
class Normal:
    """Block-arrow normal equations: A (k,k), B (S,k,m), D (S,m,m), g_theta (k), g_eta (S,m)."""

    A: np.ndarray
    B: np.ndarray
    D: np.ndarray
    g_theta: np.ndarray
    g_eta: np.ndarray


def normal_equations(ev: Evaluation, rows: Rows, nuis: Nuisance, S: int, row_scale: np.ndarray | None = None) -> Normal:
    """J^T J and J^T r with the per-segment structure (rows optionally rescaled)."""
    jt, je, r = ev.j_theta, ev.j_eta, ev.r
    # A replay on the edge of diverging has enormous derivatives: bound them so the normal
    # equations stay finite (the step is then tiny, and the damping takes care of the rest).
    jt, je = np.clip(jt, -1e120, 1e120), np.clip(je, -1e120, 1e120)
    if row_scale is not None:
        jt, je, r = jt * row_scale[:, None], je * row_scale[:, None], r * row_scale
    k, m = jt.shape[1], je.shape[1]
    seg = rows.seg
    A = jt.T @ jt
    g_theta = jt.T @ r
    if _segment_sums is not None:
        # The Jacobians come as transposes of (columns, samples) arrays (replays.py): the
        # compiled sums read those rows along the samples, with no copy.
        B, D, g_eta = _segment_sums(
            np.ascontiguousarray(seg, dtype=np.int64),
            np.ascontiguousarray(jt.T, dtype=float),
            np.ascontiguousarray(je.T, dtype=float),
            np.ascontiguousarray(r, dtype=float),
            np.zeros((S, k, m)),
            np.zeros((S, m, m)),
            np.zeros((S, m)),
        )
        return _with_prior(A, B, D, g_theta, g_eta, ev, nuis)
    B = np.empty((S, k, m))
    for a in range(k):
        if not jt[:, a].any():
            B[:, a, :] = 0.0
            continue
        for b in range(m):
            B[:, a, b] = np.bincount(seg, weights=jt[:, a] * je[:, b], minlength=S)
    D = np.empty((S, m, m))
    for a in range(m):
        for b in range(a, m):
            D[:, a, b] = D[:, b, a] = np.bincount(seg, weights=je[:, a] * je[:, b], minlength=S)
    g_eta = np.stack([np.bincount(seg, weights=je[:, a] * r, minlength=S) for a in range(m)], axis=1)
    return _with_prior(A, B, D, g_theta, g_eta, ev, nuis)


def _with_prior(A, B, D, g_theta, g_eta, ev: Evaluation, nuis: Nuisance) -> Normal:
    """The corrections' Gaussian prior added to their block and gradient."""
    m = D.shape[1]
    inv_var = 1.0 / np.array(nuis.prior_sigma) ** 2
    D = D + np.eye(m)[None] * inv_var[None, :, None]
    g_eta = g_eta + ev.eta * inv_var[None, :]
    return Normal(A, B, D, g_theta, g_eta)


def _solve(ne: Normal, lam: float, lo, hi, theta, active) -> tuple[np.ndarray, np.ndarray]:
    m = ne.D.shape[1]
    Dd = ne.D + lam * np.einsum("sii->si", ne.D)[:, :, None] * np.eye(m)[None] + 1e-12 * np.eye(m)[None]
    Dinv = np.linalg.inv(Dd)
    d_theta = np.zeros(len(theta))
    act = np.nonzero(active)[0]
    if len(act):
        A = ne.A[np.ix_(act, act)]
        B = ne.B[:, act, :]
        Ad = A + lam * np.diag(np.diag(A)) + 1e-9 * np.eye(len(act)) * max(np.trace(A) / len(act), 1e-12)
        BD = np.einsum("skm,smn->skn", B, Dinv)
        schur = Ad - np.einsum("skn,sjn->kj", BD, B)
        rhs = ne.g_theta[act] - np.einsum("skn,sn->k", BD, ne.g_eta)
        try:
            step = -np.linalg.solve(schur, rhs)
        except np.linalg.LinAlgError:
            step = -np.linalg.lstsq(schur, rhs, rcond=None)[0]
        d_theta[act] = step
        d_theta = np.clip(theta + d_theta, lo, hi) - theta
    d_eta = -np.einsum("smn,sn->sm", Dinv, ne.g_eta + np.einsum("skm,k->sm", ne.B, d_theta))
    return d_theta, d_eta


def schur_information(ne: Normal) -> np.ndarray:
    """Information on the effect parameters after the per-segment corrections are profiled out."""
    k = ne.A.shape[0]
    if k == 0:
        return np.zeros((0, 0))
    Dinv = np.linalg.inv(ne.D)
    BD = np.einsum("skm,smn->skn", ne.B, Dinv)
    return ne.A - np.einsum("skn,sjn->kj", BD, ne.B)


@dataclass
class LMResult:
    theta: np.ndarray
    eta: np.ndarray
    evaluation: Evaluation
    cost: float
    iterations: int
    converged: bool
    history: list[float] = field(default_factory=list)


LMGenerator = Generator[Request, Evaluation, LMResult]


class Race:
    """Shared by fits run side by side: the best cost so far. A fit whose cost stays many
    times the leader's stops refining (it cannot be named, nor tie with the leader)."""

    FACTOR = 4.0  # in cost: twice the leader's gap

    def __init__(self) -> None:
        self.best = float("inf")

    def behind(self, cost: float) -> bool:
        self.best = min(self.best, cost)
        return cost > self.FACTOR * self.best


def lm(
    problem: Problem,
    theta0: Sequence[float],
    *,
    eta0: np.ndarray | None = None,
    active: np.ndarray | None = None,
    max_iter: int = 25,
    rtol: float = 1e-3,
    race: Race | None = None,
) -> LMGenerator:
    """Levenberg-Marquardt as a generator: yields Requests, receives Evaluations.

    Minimises the weighted residuals plus the corrections' prior over (theta, eta); frozen
    parameters (active False) stay where they start.
    """
    theta = np.clip(np.asarray(theta0, dtype=float), problem.lo, problem.hi)
    S, m = problem.sset.n, problem.nuis.m
    eta = np.zeros((S, m)) if eta0 is None else eta0.copy()
    active = np.ones(len(theta), dtype=bool) if active is None else np.asarray(active, dtype=bool)
    ev = yield Request(theta, eta, active)
    cost = ev.cost(problem.nuis)
    if not np.isfinite(cost):
        raise FloatingPointError("the model does not run from the flight's measured states")
    lam, history, converged, it = 1e-3, [cost], False, 0
    for it in range(1, max_iter + 1):
        ne = normal_equations(ev, problem.rows, problem.nuis, S)
        with np.errstate(all="ignore"):
            d_theta, d_eta = _solve(ne, lam, problem.lo, problem.hi, theta, active)
        if not (np.all(np.isfinite(d_theta)) and np.all(np.isfinite(d_eta))):
            lam *= 8.0  # an overflowing Jacobian (a replay on the edge of diverging): damp harder
            if lam > 1e8:
                break
            continue
        trial = yield Request(theta + d_theta, eta + d_eta, active)
        new_cost = trial.cost(problem.nuis)
        if new_cost < cost:
            gain = (cost - new_cost) / max(cost, 1e-300)
            theta, eta, ev, cost = theta + d_theta, eta + d_eta, trial, new_cost
            history.append(cost)
            lam = max(lam / 4.0, 1e-7)
            if gain < rtol:
                converged = True
                break
            if race is not None and race.behind(cost) and it >= 3:
                break
        else:
            lam *= 8.0
            if lam > 1e8:
                converged = True  # no descent direction left at this resolution
                break
    return LMResult(theta, eta, ev, cost, it, converged, history)


def run_lockstep(problems: Sequence[Problem], generators: Sequence[LMGenerator]) -> list[LMResult | Exception]:
    """Drive several LM generators together, one batch replay per round."""
    results: list[LMResult | Exception | None] = [None] * len(problems)
    pending: dict[int, Request] = {}
    for i, g in enumerate(generators):
        try:
            pending[i] = next(g)
        except StopIteration as stop:  # pragma: no cover - an LM always asks once
            results[i] = stop.value
    while pending:
        idx = list(pending)
        evs = evaluate_many([problems[i] for i in idx], [pending[i] for i in idx])
        nxt: dict[int, Request] = {}
        for i, ev in zip(idx, evs):
            if isinstance(ev, Exception):
                results[i] = ev
                generators[i].close()
                continue
            try:
                nxt[i] = generators[i].send(ev)
            except StopIteration as stop:
                results[i] = stop.value
            except FloatingPointError as exc:
                results[i] = exc
        pending = nxt
    return results  # type: ignore[return-value]


def segment_costs(ev: Evaluation, rows: Rows, nuis: Nuisance, S: int) -> np.ndarray:
    """Each segment's share of the cost: its weighted residuals and its corrections' prior."""
    r = np.where(np.isfinite(ev.r), np.clip(ev.r, -1e150, 1e150), 1e150)
    with np.errstate(over="ignore"):
        own = np.bincount(rows.seg, weights=r * r, minlength=S)
    return own + ((ev.eta / np.array(nuis.prior_sigma)) ** 2).sum(axis=1)


def _merge(base: Evaluation, new: Evaluation, take: np.ndarray, rows: Rows) -> Evaluation:
    """base with the rows (and corrections) of the segments in `take` replaced by new's."""
    mask = take[rows.seg]
    raw = {}
    for name, sl in rows.slices.items():
        m = take[rows.seg[sl]]
        raw[name] = np.where(m, new.raw[name], base.raw[name])
    out = Evaluation(base.theta, np.where(take[:, None], new.eta, base.eta), np.where(mask, new.r, base.r), raw)
    if base.j_eta is not None and new.j_eta is not None:
        out.j_eta = np.where(mask[None, :], new.j_eta.T, base.j_eta.T).T  # stays a transpose (see normal_equations)
        out.j_theta = base.j_theta
    return out


def lm_segments(
    problem: Problem,
    eta0: np.ndarray | None = None,
    *,
    starts: Sequence[np.ndarray] = (),
    max_iter: int = 10,
    rtol: float = 3e-3,
    race: Race | None = None,
) -> LMGenerator:
    """LM over the start corrections only (a frozen model): segments are then independent, so
    each keeps its own damping and accepts its own steps, and may take the best of several
    starting points. One slow segment on the unstable branch no longer holds the others."""
    S, m = problem.sset.n, problem.nuis.m
    theta = np.zeros(0)
    none = np.zeros(0, dtype=bool)
    eta = np.zeros((S, m)) if eta0 is None else eta0.copy()
    ev = yield Request(theta, eta, none)
    cost = segment_costs(ev, problem.rows, problem.nuis, S)
    for alt in starts:
        if alt is None or alt.shape != eta.shape:
            continue
        other = yield Request(theta, alt.copy(), none)
        c2 = segment_costs(other, problem.rows, problem.nuis, S)
        take = c2 < cost
        if take.any():
            ev, cost = _merge(ev, other, take, problem.rows), np.where(take, c2, cost)
    if not np.all(np.isfinite(cost)) or cost.sum() >= 1e149:
        raise FloatingPointError("the model does not run from the flight's measured states")
    lam = np.full(S, 1e-3)
    done = np.zeros(S, dtype=bool)
    history, it = [float(cost.sum())], 0
    eye = np.eye(m)[None]
    for it in range(1, max_iter + 1):
        ne = normal_equations(ev, problem.rows, problem.nuis, S)
        Dd = ne.D + lam[:, None, None] * np.einsum("sii->si", ne.D)[:, :, None] * eye + 1e-12 * eye
        with np.errstate(all="ignore"):
            try:
                step = -np.linalg.solve(Dd, ne.g_eta[..., None])[..., 0]
            except np.linalg.LinAlgError:
                step = np.zeros_like(ev.eta)
        bad = ~np.all(np.isfinite(step), axis=1)
        step[bad] = 0.0  # such a segment just does not move this round
        trial = yield Request(theta, ev.eta + step, none)
        c2 = segment_costs(trial, problem.rows, problem.nuis, S)
        take = c2 < cost
        gain = np.where(take, (cost - c2) / np.maximum(cost, 1e-300), 0.0)
        if take.any():
            ev = _merge(ev, trial, take, problem.rows)
            cost = np.where(take, c2, cost)
        lam = np.where(take, np.maximum(lam / 4.0, 1e-7), lam * 8.0)
        history.append(float(cost.sum()))
        # A segment is done when its step gains almost nothing, or when steps keep failing
        # after the damping has grown to where the step is a short gradient step.
        done = done | (take & (gain < rtol)) | (~take & (lam >= 1.0))
        if np.all(done) or (race is not None and race.behind(float(cost.sum())) and it >= 3):
            break
    return LMResult(theta, ev.eta, ev, float(cost.sum()), it, True, history)


def levenberg_marquardt(problem: Problem, theta0: Sequence[float], **kw) -> LMResult:
    """One LM fit on its own (the lockstep driver with a single problem)."""
    (res,) = run_lockstep([problem], [lm(problem, theta0, **kw)])
    if isinstance(res, Exception):
        raise res
    return res
