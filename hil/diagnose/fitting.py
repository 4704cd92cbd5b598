"""Levenberg-Marquardt on batch replays: effect parameters plus per-segment start corrections.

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

from dataclasses import dataclass, field
from typing import Callable, Generator, Sequence

import numpy as np

from hil.diagnose.data import FlightData
from hil.diagnose.segments import SegmentSet, Variant, residuals, simulate

MAX_BATCH_COLUMNS = 3000  # bounds memory of one replay (steps x 13 x columns doubles)


@dataclass(frozen=True)
class Nuisance:
    """State components corrected per segment, with the prior sigma of each correction."""

    index: tuple[int, ...]
    prior_sigma: tuple[float, ...]
    step: tuple[float, ...]

    @property
    def m(self) -> int:
        return len(self.index)


# Start-state components corrected per segment: body velocity and yaw rate. (Correcting roll,
# pitch and their rates too was tried: no better fits, 1.6 times the replay columns.)
NUISANCE_SET = "uvwr"


def nuisance_for(data: FlightData) -> Nuisance:
    """Which start-state components a flight leaves uncertain enough to estimate, and how
    uncertain: the smoothed start state's noise (twice, for slack), or the model's guess."""
    ch = data.channels
    rate = {c: max(2.0 * ch[c].noise / np.sqrt(15.0), 3e-4) for c in ("p_rad_s", "q_rad_s", "r_rad_s")}
    ang = {c: max(2.0 * ch[c].noise / np.sqrt(15.0), 3e-4) for c in ("roll_rad", "pitch_rad")}
    if data.has_position:
        vel = {c: max(2.0 * ch[c].noise / np.sqrt(5.0), 2e-3) for c in ("u_m_s", "v_m_s", "w_m_s")}
    else:
        # Without positioning, surge and sway at a restart are unmeasured; heave from the depth rate.
        w_sigma = max(2.0 * ch["depth_m"].noise / 0.8, 2e-3) if "depth_m" in ch else 0.05
        vel = {"u_m_s": 0.1, "v_m_s": 0.03, "w_m_s": w_sigma}
    table = {"u": (7, vel["u_m_s"], 1e-3), "v": (8, vel["v_m_s"], 1e-3), "w": (9, vel["w_m_s"], 1e-3),
             "p": (10, rate["p_rad_s"], 1e-4), "q": (11, rate["q_rad_s"], 1e-4), "r": (12, rate["r_rad_s"], 1e-4),
             # quaternion x, y: half the roll and pitch angle for small corrections
             "x": (4, 0.5 * ang["roll_rad"], 5e-5), "y": (5, 0.5 * ang["pitch_rad"], 5e-5)}
    chosen = [table[k] for k in NUISANCE_SET]
    return Nuisance(tuple(c[0] for c in chosen), tuple(c[1] for c in chosen), tuple(c[2] for c in chosen))


@dataclass
class Rows:
    """Row layout of the stacked residual vector: channel blocks of samples."""

    channels: tuple[str, ...]
    slices: dict[str, slice]
    seg: np.ndarray
    weight: np.ndarray  # per row
    n_equiv: float = 0.0  # rows counted as 10 Hz samples: the cost of a fit down to the noise

    @property
    def n(self) -> int:
        return len(self.seg)


def row_layout(data: FlightData, sset: SegmentSet) -> Rows:
    """Stack channels; each channel counts as if sampled at 10 Hz, normalised by its noise."""
    names = tuple(sorted(sset.samples))
    slices, segs, weights, i, equiv = {}, [], [], 0, 0.0
    for name in names:
        sm = sset.samples[name]
        ch = data.channels[name]
        dt = float(np.median(np.diff(ch.t_s))) if len(ch.t_s) > 1 else 0.1
        w = np.sqrt(min(1.0, dt / 0.1)) / ch.noise
        slices[name] = slice(i, i + len(sm.y))
        segs.append(sm.seg)
        weights.append(np.full(len(sm.y), w))
        equiv += len(sm.y) * min(1.0, dt / 0.1)
        i += len(sm.y)
    return Rows(names, slices, np.concatenate(segs), np.concatenate(weights), equiv)


@dataclass
class Evaluation:
    """Weighted residuals at one point, with Jacobians when asked for."""

    theta: np.ndarray
    eta: np.ndarray  # (S, m)
    r: np.ndarray  # weighted residual rows
    raw: dict[str, np.ndarray]  # channel -> unweighted residuals
    j_theta: np.ndarray | None = None  # (n, k): zero columns for frozen parameters
    j_eta: np.ndarray | None = None  # (n, m): derivative w.r.t. the row's own segment correction

    def cost(self, nuis: Nuisance) -> float:
        if not np.all(np.isfinite(self.r)):
            return float("inf")
        prior = (self.eta / np.array(nuis.prior_sigma)) ** 2
        with np.errstate(over="ignore"):
            return float(self.r @ self.r + prior.sum())

    def strip(self) -> "Evaluation":
        """Without the Jacobians (to send across processes cheaply)."""
        return Evaluation(self.theta, self.eta, self.r, self.raw)


@dataclass(frozen=True)
class Request:
    """An evaluation an LM asks for: where, and which parameters need difference columns."""

    theta: np.ndarray
    eta: np.ndarray
    active: np.ndarray  # bool (k,)
    jac: bool = True


@dataclass
class Problem:
    """One model family on one segment set: residuals as a function of (theta, eta)."""

    data: FlightData
    sset: SegmentSet
    make_variant: Callable[[np.ndarray], Variant]
    nuis: Nuisance
    rows: Rows
    theta_step: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    def _offsets(self, eta: np.ndarray) -> np.ndarray:
        off = np.zeros((13, self.sset.n))
        for i, idx in enumerate(self.nuis.index):
            off[idx] = eta[:, i]
        return off

    def columns(self, req: Request) -> tuple[list[Variant], list[np.ndarray], list[float]]:
        """Variants (and start offsets) to replay for one request: base, then differences."""
        if not (np.all(np.isfinite(req.theta)) and np.all(np.isfinite(req.eta))):
            raise FloatingPointError("the fit left the finite numbers")
        base = self.make_variant(req.theta)
        variants, offsets, steps = [base], [self._offsets(req.eta)], []
        if req.jac:
            for j in np.nonzero(req.active)[0]:
                h = self.theta_step[j]
                if req.theta[j] + h > self.hi[j]:
                    h = -h  # step inwards at an upper bound
                t = req.theta.copy()
                t[j] += h
                steps.append(h)
                variants.append(self.make_variant(t))
                offsets.append(offsets[0])
            for i in range(self.nuis.m):
                e = req.eta.copy()
                e[:, i] += self.nuis.step[i]
                variants.append(base)
                offsets.append(self._offsets(e))
        return variants, offsets, steps

    def evaluation(self, req: Request, res: dict[str, np.ndarray], steps: list[float]) -> Evaluation:
        """Turn replayed residuals (K, M) per channel into weighted rows and Jacobians."""
        with np.errstate(all="ignore"):  # a diverged replay is non-finite; it is rejected, not an error
            return self._evaluation(req, res, steps)

    def _evaluation(self, req: Request, res: dict[str, np.ndarray], steps: list[float]) -> Evaluation:
        n = self.rows.n
        K = next(iter(res.values())).shape[0]
        stacked = np.empty((K, n))
        for name in self.rows.channels:
            stacked[:, self.rows.slices[name]] = res[name]
        stacked *= self.rows.weight[None, :]
        raw = {name: res[name][0] for name in self.rows.channels}
        ev = Evaluation(req.theta.copy(), req.eta.copy(), stacked[0], raw)
        if req.jac:
            k = len(req.theta)
            act = np.nonzero(req.active)[0]
            jt = np.zeros((n, k))
            if len(act):
                jt[:, act] = ((stacked[1:1 + len(act)] - stacked[0]) / np.array(steps)[:, None]).T
            je = ((stacked[1 + len(act):] - stacked[0]) / np.array(self.nuis.step)[:, None]).T
            jt[~np.isfinite(jt)] = 0.0
            je[~np.isfinite(je)] = 0.0
            ev.j_theta, ev.j_eta = jt, je
        return ev


def evaluate_many(problems: Sequence[Problem], requests: Sequence[Request]) -> list[Evaluation]:
    """Serve several problems' requests (same flight, same segment set) with batch replays."""
    if not problems:
        return []
    data, sset = problems[0].data, problems[0].sset
    out: list[Evaluation | Exception | None] = [None] * len(problems)
    plans = []
    for i, (p, r) in enumerate(zip(problems, requests)):
        try:
            plans.append(p.columns(r))
        except (FloatingPointError, ValueError) as exc:  # one fit gone astray; the others go on
            out[i] = exc if isinstance(exc, FloatingPointError) else FloatingPointError(str(exc))
            plans.append(None)
    chunk: list[int] = []
    width = 0

    def flush():
        nonlocal chunk, width
        if not chunk:
            return
        variants = [v for i in chunk for v in plans[i][0]]
        offsets = [o for i in chunk for o in plans[i][1]]
        with np.errstate(all="ignore"):
            res = residuals(simulate(data, sset, variants, offsets), sset)
        start = 0
        for i in chunk:
            count = len(plans[i][0])
            part = {c: r[start:start + count] for c, r in res.items()}
            out[i] = problems[i].evaluation(requests[i], part, plans[i][2])
            start += count
        chunk, width = [], 0

    for i, plan in enumerate(plans):
        if plan is None:
            continue
        cols = len(plan[0]) * sset.n
        if chunk and width + cols > MAX_BATCH_COLUMNS:
            flush()
        chunk.append(i)
        width += cols
    flush()
    return out  # type: ignore[return-value]


@dataclass
class Normal:
    """Block-arrow normal equations: A (k,k), B (S,k,m), D (S,m,m), g_theta (k), g_eta (S,m)."""

    A: np.ndarray
    B: np.ndarray
    D: np.ndarray
    g_theta: np.ndarray
    g_eta: np.ndarray


def normal_equations(ev: Evaluation, rows: Rows, nuis: Nuisance, S: int,
                     row_scale: np.ndarray | None = None) -> Normal:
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


def lm(problem: Problem, theta0: Sequence[float], *, eta0: np.ndarray | None = None,
       active: np.ndarray | None = None, max_iter: int = 25, rtol: float = 1e-3,
       race: Race | None = None) -> LMGenerator:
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
        out.j_eta = np.where(mask[:, None], new.j_eta, base.j_eta)
        out.j_theta = base.j_theta
    return out


def lm_segments(problem: Problem, eta0: np.ndarray | None = None, *, starts: Sequence[np.ndarray] = (),
                max_iter: int = 10, rtol: float = 3e-3, race: Race | None = None) -> LMGenerator:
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


def channel_statistics(ev: Evaluation, rows: Rows, S: int) -> dict[str, tuple[float, float, int]]:
    """Per channel: mean squared raw residual, correlation inflation (AR(1)), sample count."""
    out = {}
    for name in rows.channels:
        e = ev.raw[name]
        seg = rows.seg[rows.slices[name]]
        n = len(e)
        mse = float(np.mean(e * e)) if n else 0.0
        same = seg[1:] == seg[:-1]
        num = float(np.sum((e[1:] * e[:-1])[same]))
        den = float(np.sum(e * e))
        rho = min(max(num / den if den > 0 else 0.0, 0.0), 0.999)
        kappa = (1.0 + rho) / (1.0 - rho)
        kappa = min(max(kappa, 1.0), max(n / (2.0 * S), 1.0))  # at least 2 independent samples a segment
        out[name] = (mse, kappa, n)
    return out


def segment_blocks(sset: SegmentSet) -> np.ndarray:
    """Cluster number of each segment: runs of segments that follow each other without a
    gap (between two held-out ones) form one block, since the model error and the start
    corrections carry over from one segment into the next."""
    plan = sset.plan
    starts = plan.t0_s[sset.index]
    block = np.zeros(sset.n, dtype=int)
    for i in range(1, sset.n):
        contiguous = sset.index[i] == sset.index[i - 1] + 1 and abs(starts[i] - starts[i - 1] - plan.length_s) < 1e-6
        block[i] = block[i - 1] + (0 if contiguous else 1)
    return block


def parameter_covariance(problem: Problem, ev: Evaluation, active: np.ndarray) -> tuple[np.ndarray, int]:
    """Covariance of the free effect parameters, and the number of clusters it rests on: a
    cluster jackknife with one cluster a block of contiguous segments.

    The model error left in a segment is smooth and runs on into the next one, so samples
    are far from independent; the scatter of the blocks' own pulls on the parameters (after
    each segment's start correction has absorbed what it can) is what the data really say.
    Each pull is scaled by the information left without its block (the one-step
    leave-one-block-out estimate, "CR3"). The plain per-segment sandwich came out narrow:
    its 95 % intervals held the hidden value in 86 % of the blind run's flights.
    """
    act = np.nonzero(active)[0]
    if ev.j_theta is None or len(act) == 0:
        return np.zeros((0, 0)), 0
    rows, S = problem.rows, problem.sset.n
    sub = Evaluation(ev.theta, ev.eta, ev.r, ev.raw, ev.j_theta[:, act], ev.j_eta)
    ne = normal_equations(sub, rows, problem.nuis, S)
    bread = schur_information(ne)
    jt = np.clip(sub.j_theta, -1e120, 1e120)
    k = len(act)
    seg = rows.seg
    # Per-segment profiled score and information: its pull on theta and its share of the
    # Schur information, each net of what its own correction takes up.
    Dinv = np.linalg.inv(ne.D)
    BD = np.einsum("skm,smn->skn", ne.B, Dinv)
    g = np.stack([np.bincount(seg, weights=jt[:, a] * ev.r, minlength=S) for a in range(k)], axis=1)
    g = g - np.einsum("skn,sn->sk", BD, ne.g_eta)
    info = np.empty((S, k, k))
    for a in range(k):
        for b in range(a, k):
            info[:, a, b] = info[:, b, a] = np.bincount(seg, weights=jt[:, a] * jt[:, b], minlength=S)
    info -= np.einsum("skn,sjn->skj", BD, ne.B)
    block = segment_blocks(problem.sset)
    G = int(block.max()) + 1
    g_b = np.zeros((G, k))
    info_b = np.zeros((G, k, k))
    np.add.at(g_b, block, g)
    np.add.at(info_b, block, info)
    left = bread[None] - info_b  # (G, k, k): the information without block b
    try:
        d = np.linalg.solve(left, g_b[:, :, None])[:, :, 0]
    except np.linalg.LinAlgError:
        d = np.einsum("gkj,gj->gk", np.linalg.pinv(left), g_b)
    d = d - d.mean(axis=0)  # at the optimum the pulls sum to ~0; centring removes the remainder
    return d.T @ d * (G - 1) / max(G, 1), G


def interval_quantile(n_clusters: int, n_params: int) -> float:
    """The two-sided 95 % quantile for an interval estimated from n_clusters clusters:
    Student's t with n_clusters - n_params degrees of freedom (few clusters, heavy tails)."""
    from scipy.stats import t as student_t

    return float(student_t.ppf(0.975, max(n_clusters - n_params, 1)))
