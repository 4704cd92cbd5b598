"""Fitting the nominal model and every candidate effect to one flight.

The nominal model is fitted first (only the per-segment start corrections are free). Each
candidate then starts from the nominal corrections; all candidates of a worker run in
lockstep (one batch replay per LM round). The held-out segments are replayed with each
fitted effect frozen: only their start corrections are estimated, so a candidate cannot tune
itself to them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from rov_hil.diagnose.candidates import Candidate, variant_of
from rov_hil.diagnose.data import FlightData
from rov_hil.diagnose.intervals import channel_statistics, interval_quantile, parameter_covariance
from rov_hil.diagnose.lm import LMResult, Race, lm, lm_segments, normal_equations, run_lockstep, schur_information
from rov_hil.diagnose.replays import Nuisance, Problem, Request, evaluate_many, nuisance_for, row_layout
from rov_hil.diagnose.segments import SegmentPlan, SegmentSet, segment_set
from rov_hil.model.vehicle import Vehicle

# Horizons a fit is first run over before the whole segment, each starting from the previous
# one's solution and the first from the measured start states. The model's straight run is
# directionally unstable (Munk moment), and a wrong model drives a replay onto the wrong
# branch within seconds: over a short horizon the problem is nearly linear, and its solution
# is what lets the full-length fit find the branch the vehicle actually took.
CONTINUATION_S = (0.75, 1.5)
STAGE_ITERATIONS = (10, 8)
# A candidate that cannot lower the nominal model's cost by this fraction over the shorter
# horizons stops there (it is still replayed and scored at what it reached).
HOPELESS = 0.02


@dataclass
class Context:
    """A flight ready for fitting: its data, segment plan and precomputed segment sets."""

    data: FlightData
    vehicle: Vehicle
    plan: SegmentPlan
    train: SegmentSet
    test: SegmentSet
    nuis: Nuisance
    short_train: dict[float, SegmentSet] = field(default_factory=dict)
    short_test: dict[float, SegmentSet] = field(default_factory=dict)

    def shortened(self, which: str, horizon_s: float) -> SegmentSet:
        cache = self.short_train if which == "train" else self.short_test
        if horizon_s not in cache:
            cache[horizon_s] = (self.train if which == "train" else self.test).truncated(horizon_s)
        return cache[horizon_s]


def make_context(data: FlightData, vehicle: Vehicle, plan: SegmentPlan) -> Context:
    return Context(data, vehicle, plan, segment_set(data, plan, plan.train, vehicle),
                   segment_set(data, plan, plan.test, vehicle), nuisance_for(data))


@dataclass
class Replay:
    """A model replayed over a segment set: per-channel statistics and start corrections."""

    stats: dict[str, tuple[float, float, int]]  # channel -> (mse, kappa, n)
    eta: np.ndarray
    cost: float
    iterations: int
    raw: dict[str, np.ndarray] = field(default_factory=dict)  # channel -> model minus measured
    horizon_cost: dict[float, float] = field(default_factory=dict)  # continuation horizon -> cost
    n_equiv: float = 0.0  # the cost a fit down to the sensor noise would have

    @property
    def rmse(self) -> dict[str, float]:
        return {c: float(np.sqrt(s[0])) for c, s in self.stats.items()}


def _problem(ctx: Context, sset: SegmentSet, cand: Candidate | None, theta_fixed=None) -> Problem:
    """Residual problem of a candidate (free parameters) or of a frozen model (none free)."""
    if cand is None or theta_fixed is not None:
        fixed = variant_of(ctx.vehicle) if cand is None else cand.variant(ctx.vehicle, theta_fixed)
        return Problem(ctx.data, sset, lambda th: fixed, ctx.nuis, row_layout(ctx.data, sset),
                       np.zeros(0), np.zeros(0), np.zeros(0))
    return Problem(ctx.data, sset, lambda th: cand.variant(ctx.vehicle, th), ctx.nuis, row_layout(ctx.data, sset),
                   np.array(cand.step), np.array(cand.lo), np.array(cand.hi))


def _replay(res: LMResult, prob: Problem) -> Replay:
    return Replay(channel_statistics(res.evaluation, prob.rows, prob.sset.n), res.eta, res.cost, res.iterations,
                  dict(res.evaluation.raw), n_equiv=prob.rows.n_equiv)


def replay_frozen(ctx: Context, which: str, models: list[tuple[Candidate | None, np.ndarray | None]],
                  starts: tuple[np.ndarray, ...] = (), max_iter: int = 10) -> list[Replay | Exception]:
    """Replay frozen models over the train or test segments, fitting only start corrections
    (from the measured states with continuation, and at full length also from `starts`,
    segment by segment whichever fits better), all models in lockstep."""
    etas: list[np.ndarray | None] = [None] * len(models)
    costs: list[dict[float, float]] = [{} for _ in models]
    for h in CONTINUATION_S:
        sset = ctx.shortened(which, h)
        probs = [_problem(ctx, sset, c, th) for c, th in models]
        # The shorter horizons only provide a starting point: a few iterations do.
        out = run_lockstep(probs, [lm_segments(p, e, max_iter=5) for p, e in zip(probs, etas)])
        etas = [o.eta if not isinstance(o, Exception) else e for o, e in zip(out, etas)]
        for c, o in zip(costs, out):
            c[h] = o.cost if not isinstance(o, Exception) else float("inf")
    sset = ctx.train if which == "train" else ctx.test
    probs = [_problem(ctx, sset, c, th) for c, th in models]
    race = Race() if len(models) > 1 else None
    out = run_lockstep(probs, [lm_segments(p, e, starts=starts, max_iter=max_iter, race=race)
                               for p, e in zip(probs, etas)])
    reps = [o if isinstance(o, Exception) else _replay(o, p) for o, p in zip(out, probs)]
    for r, c in zip(reps, costs):
        if not isinstance(r, Exception):
            r.horizon_cost = c
    return reps


def replay_nominal(data: FlightData, vehicle: Vehicle, plan: SegmentPlan) -> tuple[Context, Replay, Replay] | None:
    """A plan's context and the nominal model replayed on its train and test segments; None
    when the nominal model does not run from the flight's states."""
    ctx = make_context(data, vehicle, plan)
    ntr = replay_frozen(ctx, "train", [(None, None)])[0]
    nte = replay_frozen(ctx, "test", [(None, None)])[0]
    if isinstance(ntr, Exception) or isinstance(nte, Exception):
        return None
    return ctx, ntr, nte


@dataclass
class CandidateFit:
    """One candidate effect fitted to the training segments and scored on the held-out ones."""

    effect: str
    params: tuple[str, ...]
    theta: np.ndarray
    ci95: np.ndarray  # (k, 2), NaN where not estimated
    revealed: dict[str, bool]
    train: Replay | None
    test: Replay | None
    iterations: int = 0
    seconds: float = 0.0
    failed: str = ""
    sensitivity: list[float] = field(default_factory=list)
    stopped_early: bool = False  # no gain over the nominal model at the shorter horizons
    snapped: dict[str, bool] = field(default_factory=dict)  # held at the vehicle file's value
    tied: dict[str, str] = field(default_factory=dict)  # parameter -> the one it follows (not separable)


def screen(ctx: Context, cands: list[Candidate], eta0: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Which parameters this flight can reveal: the cost rise a plausible change would cause,
    after the start corrections have absorbed what they can (Schur complement). Also which
    tieable parameters must follow their partner: (free, rise, tie) per candidate."""
    probs = [_problem(ctx, ctx.train, c) for c in cands]
    reqs = [Request(np.array(c.start, dtype=float), eta0, np.ones(c.k, dtype=bool)) for c in cands]
    out = []
    for c, p, ev in zip(cands, probs, evaluate_many(probs, reqs)):
        ne = normal_equations(ev, p.rows, ctx.nuis, ctx.train.n)
        info = schur_information(ne)
        threshold = max(25.0, 0.01 * p.rows.n)
        out.append(tie_plan(c, info, threshold))
    return out


def tie_plan(c: Candidate, info: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Free parameters, their cost rise, and ties (-1: none) from the Schur information.

    A pair that may be tied is fitted apart only when each member still shows a plausible
    change after the other has taken up what it can (its conditional information); else
    the pair moves as one (the tied parameter follows its partner) if that shows."""
    pl = np.array(c.plausible)
    rise = np.diag(info) * pl**2
    free = rise >= threshold
    tie = np.full(c.k, -1, dtype=int)
    for i, j in enumerate(c.ties):
        if j < 0:
            continue
        a, b, x = info[i, i], info[j, j], info[i, j]
        cond_i = (a - x * x / b) * pl[i] ** 2 if b > 0 else rise[i]
        cond_j = (b - x * x / a) * pl[j] ** 2 if a > 0 else rise[j]
        if free[i] and free[j] and cond_i >= threshold and cond_j >= threshold:
            continue  # separable
        together = (a + 2.0 * x + b) * pl[j] ** 2
        free[i] = False
        tie[i] = j
        free[j] = together >= threshold
        rise[j] = max(rise[j], together)
    return free, rise, tie


def _set_interval(fit: CandidateFit, prob: Problem, res: LMResult, keep: np.ndarray,
                  keep_others: bool = False) -> None:
    """Fitted values and 95% intervals of the free parameters from the final Jacobian."""
    cov, clusters = parameter_covariance(prob, res.evaluation, keep)
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    if keep_others:
        fit.theta = np.where(keep, res.theta, fit.theta)
    else:
        fit.theta = res.theta.copy()
    q = interval_quantile(clusters, int(np.count_nonzero(keep)))
    fit.ci95[keep, 0] = res.theta[keep] - q * sd
    fit.ci95[keep, 1] = res.theta[keep] + q * sd


def _expand_ties(fit: CandidateFit) -> None:
    """A tied parameter takes its partner's value, interval and held-at-file flag."""
    for name, partner in fit.tied.items():
        i, j = fit.params.index(name), fit.params.index(partner)
        fit.theta[i] = fit.theta[j]
        fit.ci95[i] = fit.ci95[j]
        if fit.snapped.get(partner):
            fit.snapped[name] = True


def fit_candidates(ctx: Context, cands: list[Candidate], nominal_train: Replay, nominal_test: Replay,
                   max_iter: int = 15, initial: list[np.ndarray | None] | None = None) -> list[CandidateFit]:
    """Fit candidates in lockstep on the training segments, then score them held out.
    `initial`: where each fit starts (a joint refit starts from where each effect was found);
    the vehicle file's values (Candidate.start) stay the reference of parsimony."""
    t0 = time.perf_counter()
    fits: list[CandidateFit] = []
    plans = screen(ctx, cands, nominal_train.eta)
    masks = [(keep, rise) for keep, rise, _ in plans]
    cands = [c.tied(tie) for c, (_, _, tie) in zip(cands, plans)]
    live = []
    for c, (keep, rise, tie) in zip(cands, plans):
        revealed = {p: bool(k or (t >= 0 and keep[t])) for p, k, t in zip(c.params, keep, tie)}
        fit = CandidateFit(c.effect, c.params, np.array(c.start, dtype=float), np.full((c.k, 2), np.nan),
                           revealed, None, None, sensitivity=rise.tolist(),
                           tied={c.params[i]: c.params[t] for i, t in enumerate(tie) if t >= 0 and keep[t]})
        if not keep.any():
            fit.failed = "this flight shows no sensitivity to it"
        else:
            live.append(len(fits))
        fits.append(fit)

    thetas = {i: np.array(cands[i].start if initial is None or initial[i] is None else initial[i], dtype=float)
              for i in live}
    thetas = {i: np.clip(th, cands[i].lo, cands[i].hi) for i, th in thetas.items()}
    # Start corrections from zero, not from the nominal fit: those were bent to make up for
    # the missing effect, and would hold a candidate on the nominal model's branch.
    etas = {i: np.zeros_like(nominal_train.eta) for i in live}
    stopped: set[int] = set()
    for h, iters in zip(CONTINUATION_S, STAGE_ITERATIONS):
        sset = ctx.shortened("train", h)
        idx = [i for i in live if not fits[i].failed]
        probs = [_problem(ctx, sset, cands[i]) for i in idx]
        gens = [lm(p, thetas[i], eta0=etas[i], active=masks[i][0], max_iter=iters) for p, i in zip(probs, idx)]
        for i, res in zip(idx, run_lockstep(probs, gens)):
            if isinstance(res, Exception):
                fits[i].failed = str(res)
                continue
            thetas[i], etas[i] = res.theta, res.eta
            fits[i].iterations += res.iterations
            if h == CONTINUATION_S[-1] and res.cost > (1.0 - HOPELESS) * nominal_train.horizon_cost.get(h, np.inf):
                stopped.add(i)
    # Final horizon: free fits for candidates still in the race; the others are only replayed
    # at what they reached (their start corrections refitted), so every one gets a score.
    idx = [i for i in live if not fits[i].failed]
    probs = [_problem(ctx, ctx.train, cands[i], thetas[i] if i in stopped else None) for i in idx]
    race = Race()
    gens = [lm_segments(p, etas[i], max_iter=6) if i in stopped else
            lm(p, thetas[i], eta0=etas[i], active=masks[i][0], max_iter=max_iter, race=race)
            for p, i in zip(probs, idx)]
    final: dict[int, tuple] = {}
    for i, p, res in zip(idx, probs, run_lockstep(probs, gens)):
        if isinstance(res, Exception):
            fits[i].failed = str(res)
            continue
        fits[i].iterations += res.iterations
        if i in stopped:
            fits[i].theta = thetas[i]
            fits[i].stopped_early = True
            fits[i].train = _replay(res, p)
            continue
        keep = masks[i][0]
        _set_interval(fits[i], p, res, keep)
        final[i] = (p, res)

    # Parsimony: a parameter that moved less than its resolution from the vehicle file's value
    # goes back to it and the rest are refitted. On this vehicle's directionally unstable
    # straight runs a spurious 0.2% port/starboard asymmetry fitted to sensor noise would turn
    # every held-out straight run, so "no change" must win when the data cannot tell.
    refit_idx, refit_probs, refit_gens = [], [], []
    for i, (p, res) in final.items():
        start = np.array(cands[i].start, dtype=float)
        keep = masks[i][0]
        near = keep & (np.abs(res.theta - start) < np.array(cands[i].resolution))
        if not near.any():
            continue
        fits[i].snapped = {cands[i].params[j]: True for j in np.nonzero(near)[0]}
        fits[i].ci95[near] = np.nan
        theta = np.where(near, start, res.theta)
        if (keep & ~near).any():
            refit_gens.append(lm(p, theta, eta0=res.eta, active=keep & ~near, max_iter=8))
            refit_probs.append(p)
        else:
            frozen = _problem(ctx, ctx.train, cands[i], theta)
            refit_gens.append(lm_segments(frozen, res.eta, max_iter=6))
            refit_probs.append(frozen)
        refit_idx.append(i)
        fits[i].theta = theta
    for i, p, res in zip(refit_idx, refit_probs, run_lockstep(refit_probs, refit_gens)):
        if isinstance(res, Exception):
            fits[i].failed = str(res)
            continue
        keep = masks[i][0] & np.array([not fits[i].snapped.get(n, False) for n in cands[i].params])
        if keep.any():
            _set_interval(fits[i], p, res, keep, keep_others=True)
        final[i] = (p, res)
    for i, (p, res) in final.items():
        if not fits[i].failed:
            fits[i].train = _replay(res, p)
    for f in fits:
        _expand_ties(f)

    done = [i for i in live if not fits[i].failed]
    # Held out: each segment's start correction from the measured state, or from where the
    # nominal model's fit put it, whichever fits this model better (the same for every model).
    tests = replay_frozen(ctx, "test", [(cands[i], fits[i].theta) for i in done], starts=(nominal_test.eta,))
    for i, rep in zip(done, tests):
        if isinstance(rep, Exception):
            fits[i].failed = f"held-out replay failed: {rep}"
        else:
            fits[i].test = rep
    spent = time.perf_counter() - t0
    for f in fits:
        f.seconds = spent / max(len(fits), 1)
    return fits
