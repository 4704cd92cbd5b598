"""Work spread over forked processes: the candidates' fits and the report's plots.

`ForkedMap(fn, n, workers)` runs fn(0) ... fn(n - 1) on `workers` processes forked from this
one. The processes inherit `fn` (a closure over the flight, the candidates, the replays) by
the fork itself, so nothing is pickled but each task's index and its result: a diagnosis's
context is tens of megabytes of arrays, which a pool's pickled arguments would copy per task.
In a daemonic process (a worker of someone else's pool, which may not fork) or with one
worker, the tasks run here in turn.
"""

from __future__ import annotations

import multiprocessing
import queue
from collections.abc import Callable, Iterator
from typing import Generic, TypeVar

import numpy as np

from rov_hil.diagnose.candidates import Candidate
from rov_hil.diagnose.fit import CandidateFit, Context, Replay, fit_candidates

T = TypeVar("T")
POLL_S = 1.0  # how often a wait for results looks whether a worker died


def can_fork(workers: int, tasks: int) -> bool:
    return workers > 1 and tasks > 1 and not multiprocessing.current_process().daemon


def _serve(fn: Callable[[int], object], tasks, results) -> None:
    while (i := tasks.get()) is not None:
        results.put((i, fn(i)))


class ForkedMap(Generic[T]):
    """`with ForkedMap(fn, n, workers) as results: for i, r in results: ...`: (i, fn(i)) for
    every i < n, in the order they finish. The workers start on entering (the caller may go
    on with other work before it reads); without them the tasks run here as they are read.
    `fn` handles its own errors (a result saying what failed); a worker that dies is a
    RuntimeError, not a hang."""

    def __init__(self, fn: Callable[[int], T], n: int, workers: int) -> None:
        self.fn, self.n = fn, n
        self.parallel = can_fork(workers, n)
        self.procs: list = []
        if self.parallel:
            ctx = multiprocessing.get_context("fork")
            self.tasks, self.results = ctx.Queue(), ctx.Queue()
            self.procs = [ctx.Process(target=_serve, args=(fn, self.tasks, self.results), daemon=True)
                          for _ in range(min(workers, n))]

    def __enter__(self) -> ForkedMap[T]:
        for i in range(self.n if self.parallel else 0):
            self.tasks.put(i)
        for p in self.procs:
            self.tasks.put(None)
            p.start()
        return self

    def __iter__(self) -> Iterator[tuple[int, T]]:
        if not self.parallel:
            for i in range(self.n):
                yield i, self.fn(i)
            return
        for _ in range(self.n):
            while True:
                try:
                    yield self.results.get(timeout=POLL_S)
                    break
                except queue.Empty:
                    dead = [p.exitcode for p in self.procs if p.exitcode not in (None, 0)]
                    if dead:
                        raise RuntimeError(f"a worker process died (exit code {dead[0]})") from None

    def __exit__(self, *exc) -> None:
        for p in self.procs:
            if p.exitcode is None and exc[0] is None:
                p.join(timeout=POLL_S)
            if p.is_alive():
                p.terminate()
                p.join()


def _failed(c: Candidate, why: str) -> CandidateFit:
    return CandidateFit(c.effect, c.params, np.array(c.start), np.full((c.k, 2), np.nan),
                        dict.fromkeys(c.params, False), None, None, failed=why)


def chunks(cands: list[Candidate], m: int, n: int) -> list[list[int]]:
    """Greedy split by replay columns (1 + parameters + corrections) into n balanced chunks."""
    load = [0] * n
    out: list[list[int]] = [[] for _ in range(n)]
    for i in sorted(range(len(cands)), key=lambda j: -cands[j].k):
        b = min(range(n), key=lambda j: load[j])
        out[b].append(i)
        load[b] += 1 + cands[i].k + m
    return [c for c in out if c]


def fit_all(ctx: Context, cands: list[Candidate], ntr: Replay, nte: Replay, workers: int,
            initial: list[np.ndarray] | None = None,
            on_chunk: Callable[[int, int], None] = lambda done, total: None) -> list[CandidateFit]:
    """Every candidate fitted against the nominal replays (ntr, nte), in chunks that run in
    lockstep, spread over `workers` processes; a chunk that raises fails its candidates
    (with the reason) and the others go on. `on_chunk(done, total)` after each chunk."""
    parallel = can_fork(workers, len(cands))
    parts = chunks(cands, ctx.nuis.m, min(len(cands), 2 * workers if parallel else 3))

    def fit_chunk(i: int) -> list[CandidateFit] | str:
        try:
            return fit_candidates(ctx, [cands[j] for j in parts[i]], ntr, nte,
                                  initial=None if initial is None else [initial[j] for j in parts[i]])
        except Exception as exc:
            return f"{type(exc).__name__}: {exc}"

    fits: dict[int, CandidateFit] = {}
    with ForkedMap(fit_chunk, len(parts), workers if parallel else 1) as results:
        for done, (i, result) in enumerate(results, 1):
            for n, j in enumerate(parts[i]):
                fits[j] = _failed(cands[j], result) if isinstance(result, str) else result[n]
            on_chunk(done, len(parts))
    return [fits[j] for j in range(len(cands))]


__all__ = ["ForkedMap", "can_fork", "chunks", "fit_all"]
