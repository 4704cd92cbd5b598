"""Replay problems for the fits: what is fitted (parameters + per-segment start corrections),
the rows of the residual, and the batch evaluation of many problems in one simulate_batch.

Many fits run in lockstep: one `simulate_batch` call serves every fit's base run and
finite-difference columns (all segments x all candidates x (1 + parameters + corrections)),
which is what makes the fits cheap: a batch step costs little more for a thousand columns
than for ten. The solver is in lm.py, the intervals in intervals.py.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from rov_hil.diagnose.data import FlightData
from rov_hil.diagnose.sampling import residual_rows
from rov_hil.diagnose.segments import SegmentSet, Variant, simulate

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

    def strip(self) -> Evaluation:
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

    def evaluation(self, req: Request, res: np.ndarray, steps: list[float]) -> Evaluation:
        """Turn replayed residuals (K, rows), unweighted, into weighted rows and Jacobians."""
        with np.errstate(all="ignore"):  # a diverged replay is non-finite; it is rejected, not an error
            return self._evaluation(req, res, steps)

    def _evaluation(self, req: Request, res: np.ndarray, steps: list[float]) -> Evaluation:
        raw = {name: res[0, self.rows.slices[name]].copy() for name in self.rows.channels}
        stacked = res * self.rows.weight[None, :]
        ev = Evaluation(req.theta.copy(), req.eta.copy(), stacked[0], raw)
        if req.jac:
            # The difference quotients as rows (columns x samples, C order), handed on as
            # their transposes: the normal equations read each column along the samples.
            act = np.nonzero(req.active)[0]
            diff = stacked[1:] - stacked[0]
            diff /= np.concatenate([np.asarray(steps, dtype=float), np.asarray(self.nuis.step, dtype=float)])[:, None]
            diff[~np.isfinite(diff)] = 0.0
            a = len(act)
            if a == len(req.theta):
                jt_rows = diff[:a]
            else:
                jt_rows = np.zeros((len(req.theta), self.rows.n))
                jt_rows[act] = diff[:a]
            ev.j_theta, ev.j_eta = jt_rows.T, diff[a:].T
        return ev


def evaluate_many(problems: Sequence[Problem], requests: Sequence[Request]) -> list[Evaluation]:
    """Serve several problems' requests (same flight, same segment set) with batch replays."""
    if not problems:
        return []
    data, sset = problems[0].data, problems[0].sset
    # Every problem of one flight and segment set has the same rows (row_layout of the two).
    rows = problems[0].rows
    layout = [(name, rows.slices[name]) for name in rows.channels]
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
            traj, bias = simulate(data, sset, variants, offsets)
            res = residual_rows(traj, sset, bias, layout, rows.n)
        del traj
        start = 0
        for i in chunk:
            count = len(plans[i][0])
            out[i] = problems[i].evaluation(requests[i], res[start:start + count], plans[i][2])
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


