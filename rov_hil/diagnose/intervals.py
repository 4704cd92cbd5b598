"""Honest intervals for fitted parameters: channel statistics, blocks of contiguous
segments, the leave-one-block-out jackknife (CR3) covariance and Student's t quantile."""

from __future__ import annotations

import numpy as np

from rov_hil.diagnose.lm import normal_equations, schur_information
from rov_hil.diagnose.replays import Evaluation, Problem, Rows
from rov_hil.diagnose.segments import SegmentSet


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
    from scipy.special import stdtrit  # scipy.stats' t.ppf is this, for a fifth of the import

    return float(stdtrit(max(n_clusters - n_params, 1), 0.975))
