"""Finding the missing term, second half: sparse regression of the residual forces (SINDy's idea).

Each measured DOF's residual force over the windows (rov_hil.diagnose.terms) is regressed on the
catalogue's terms averaged over the same windows, by sequentially thresholded least squares
(STLSQ) and, for up to three terms, every support in closed form. The support is chosen on
the held-out segments (the diagnosis's own split): the fewest terms whose held-out error is
within one standard error of the best. Coefficients come with 95% intervals from a cluster
(per segment) sandwich.

The terms found are a proposal: the workflow then fits them as an `[effects.extra_force]`
candidate by the same multiple-shooting replay as every library effect, and scores them on
the held-out segments (rov_hil.diagnose.search).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from rov_hil.diagnose.intervals import interval_quantile
from rov_hil.diagnose.terms import ResidualForces
from rov_hil.model.force_terms import PRODUCT_TERMS, SWELL_TERMS, TERM_INDEX, TERMS, coefficient_unit, words

# A thruster running times the water's speed along it (on_NAME_x_speed): kept only where a
# support with one lowers the DOF's held-out error by this share (speed_products).
SPEED_TERMS = tuple(j for j in PRODUCT_TERMS if j not in SWELL_TERMS)
SPEED_MARGIN = 0.20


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
    alternative: TermFit | None = None
    settings: dict[str, float] = field(default_factory=dict)  # the swell's period and decay, if one is among the terms
    # The support with a thruster's speed product that the margin turned down (speed_products):
    # a second thing for the replay to try when the chosen terms leave the gap above the floor.
    with_speed: TermFit | None = None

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
        return words(self.table() | self.settings, self.dof)[0] if self.terms else f"{self.dof}: no term"

    def with_intervals(self) -> list[str]:
        out = []
        for t, c, (lo, hi) in zip(self.terms, self.coef, self.ci95):
            out.append(f"{t} = {c:.4g} {coefficient_unit(self.dof, t)} (95% {lo:.4g} to {hi:.4g})")
        return out


def _stlsq(G: np.ndarray, b: np.ndarray, n: int, threshold: float, ridge: float = 1e-6, iters: int = 10) -> np.ndarray:
    """Sequentially thresholded least squares on standardised columns, from the training
    Gram matrix G = Z'Z and b = Z'y of n rows (the normal equations of every active set are
    G's sub-blocks: no pass over the rows per iteration)."""
    k = len(b)
    active = np.ones(k, dtype=bool)
    coef = np.zeros(k)
    for _ in range(iters):
        if not active.any():
            return np.zeros(k)
        idx = np.nonzero(active)[0]
        sol = np.linalg.solve(G[np.ix_(idx, idx)] + ridge * n * np.eye(len(idx)), b[idx])
        coef = np.zeros(k)
        coef[idx] = sol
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
    Zt, yt, Zh, yh = Z[train], y[train], Z[test], y[test]
    G, b = Zt.T @ Zt, Zt.T @ yt
    full = _ols(Zt, yt)
    top = float(np.max(np.abs(full))) if len(full) else 0.0
    supports: dict[tuple[int, ...], float] = {(): base}
    path = []
    seg = rf.segment
    for thr in np.geomspace(max(top, 1e-9) * 1e-3, max(top, 1e-9) * 1.01, 40):
        c = _stlsq(G, b, len(yt), thr)
        sup = tuple(int(i) for i in np.nonzero(c)[0])
        if len(sup) > max_terms or sup in supports:
            continue
        sol = _ols(Zt[:, list(sup)], yt)
        err = yh - Zh[:, list(sup)] @ sol
        supports[sup] = float(np.mean(err ** 2))
        path.append((float(thr), tuple(TERMS[cols[i]].name for i in sup), supports[sup]))
    # Every support of up to EXHAUSTIVE terms too (closed form from the Gram matrices, all at
    # once): STLSQ and forward selection follow the strongest correlate (on a sinking vehicle
    # the heave speed w, which the missing force drives) and may never visit the right pair.
    # A support the path scored keeps the path's score; of the thousands of others only those
    # within one standard error of the best can be chosen, so only those become tuples.
    groups = _exhaustive(Zt, yt, Zh, yh, min(EXHAUSTIVE, max_terms))
    for combos, mse in groups:
        for sup in supports:
            if len(sup) == combos.shape[1]:
                mse[np.all(combos == np.array(sup), axis=1)] = np.inf

    # Held-out error per segment, for the standard error of the best.
    def per_segment(sup):
        sol = _ols(Zt[:, list(sup)], yt) if sup else np.zeros(0)
        err = yh - (Zh[:, list(sup)] @ sol if sup else 0.0)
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
        names = tuple(TERMS[cols[i]].name for i in sup)
        settings = rf.settings if any(n.startswith("swell_") for n in names) else {}
        return TermFit(dof, names, coef, _cluster_intervals(Xs, y, coef, seg), mse, base, list(record), alternative,
                       dict(settings))

    alternative = term_fit(alt, alt_mse) if alt is not None else None
    return term_fit(chosen, supports[chosen], alternative, path)


def find_terms(rf: ResidualForces, max_terms: int = 4) -> dict[str, TermFit]:
    """The sparse fit of every measured DOF's residual force; the thrusters' speed products
    kept only where they beat the catalogue without them by SPEED_MARGIN (speed_products)."""
    return {dof: speed_products(rf, dof, max_terms) for dof in rf.dofs}


def speed_products(rf: ResidualForces, dof: str, max_terms: int) -> TermFit:
    """The fit of one DOF without the speed products, and with them when they are usable: a
    thruster running times its speed correlates with what a thruster's run does to the
    state (a dive's depth and heave speed), so with them offered the one-standard-error rule
    may trade a right simple term for a product, or a best support of more terms may make a
    right single term fall outside its standard error. They are kept only when a support
    with one of them lowers the held-out error by the margin; one that lowers it by less is
    kept beside (with_speed), for the replay to try."""
    allowed = rf.allowed.get(dof, np.ones(len(rf.usable), dtype=bool))
    plain_mask = allowed.copy()
    plain_mask[list(SPEED_TERMS)] = False
    plain = sparse_terms(rf, dof, max_terms, plain_mask)
    if not (rf.usable & allowed)[list(SPEED_TERMS)].any():
        return plain
    full = sparse_terms(rf, dof, max_terms, allowed)
    if not any(TERM_INDEX[t] in SPEED_TERMS for t in full.terms) or full.heldout_mse >= plain.heldout_mse:
        return plain
    if full.heldout_mse < (1.0 - SPEED_MARGIN) * plain.heldout_mse:
        return full
    return dataclasses.replace(plain, with_speed=dataclasses.replace(full, alternative=None, path=[]))


__all__ = ["TermFit", "find_terms", "sparse_terms"]
