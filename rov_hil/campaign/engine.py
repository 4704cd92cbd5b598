"""The campaign engine: tasks on a Dask cluster, each result handed back as it finishes.

By default a LocalCluster with one single-threaded worker process per core, started and
stopped here; with a scheduler address, an existing cluster (the same code path: both are a
`distributed.Client`). A task that raises comes back as an error record and the others go
on; a worker that dies has its tasks rescheduled by the scheduler on the workers left
(Dask's `distributed.scheduler.allowed-failures`, 3 by default), and a task that kills
more workers than that is recorded as failed with Dask's KilledWorker message.
"""

from __future__ import annotations

import importlib.util
import logging
import os
import socket
import sys
import time
import traceback
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

from rov_hil.errors import UserError
from rov_hil.progress import Progress


@dataclass(frozen=True)
class Task:
    """One unit of work: a stable id (what --resume matches on) and the arguments of fn."""

    id: str
    args: tuple
    label: str = ""


@dataclass
class Outcome:
    """What came back for one task: its value, or the error that stopped it."""

    task: Task
    ok: bool
    value: Any = None
    error: str | None = None
    seconds: float = 0.0  # wall time inside the task, on the worker
    cpu_s: float = 0.0  # CPU time of the worker process over the task (robust to a busy machine)
    worker: str = ""
    started_unix_s: float = 0.0
    extra: dict = field(default_factory=dict)


def run_guarded(fn: Callable, args: tuple) -> dict:
    """Run fn(*args) on a worker; an exception becomes a record, not a lost task."""
    t0 = time.time()
    start = time.perf_counter()
    cpu0 = time.process_time()
    worker = f"{socket.gethostname()}:{os.getpid()}"
    try:
        value = fn(*args)
    except Exception as exc:
        last = traceback.extract_tb(exc.__traceback__)[-1] if exc.__traceback__ else None
        where = f" ({os.path.basename(last.filename)}:{last.lineno})" if last else ""
        return {"ok": False, "error": f"{type(exc).__name__}: {exc}{where}".replace("\n", " "),
                "seconds": time.perf_counter() - start, "cpu_s": time.process_time() - cpu0, "worker": worker,
                "started": t0}
    return {"ok": True, "value": value, "seconds": time.perf_counter() - start, "cpu_s": time.process_time() - cpu0,
            "worker": worker, "started": t0}


def dashboard_note(link: str | None) -> str:
    """The line that tells the user where to watch, or why they cannot."""
    if importlib.util.find_spec("bokeh") is None:
        return ("dashboard: unavailable (bokeh is not installed; `pip install 'bokeh>=3.1'` into this "
                "environment, or the dask scheduler's, gives one)")
    return f"dashboard: {link}" if link else "dashboard: not served by this scheduler"


class Engine:
    """`with Engine(scheduler=None, workers=None) as eng: eng.run(fn, tasks, on_done)`."""

    def __init__(self, scheduler: str | None = None, workers: int | None = None, *,
                 stream=None, connect_timeout_s: float = 20.0, command: str = "hil campaign") -> None:
        if workers is not None and workers < 1:
            raise UserError("--workers must be at least 1")
        if scheduler is not None and workers is not None:
            raise UserError("--workers sizes the local cluster; an existing cluster (--scheduler) has its own")
        self.scheduler = scheduler
        self.workers = workers or os.cpu_count() or 1
        self.stream = stream or sys.stderr
        self.connect_timeout_s = connect_timeout_s
        self.command = command  # who the engine's lines speak for
        self.cluster = None
        self.client = None

    def __enter__(self) -> Engine:
        try:
            from distributed import Client, LocalCluster
        except ImportError:  # pragma: no cover - a dependency of the project
            raise UserError(f"{self.command} needs dask.distributed: pip install 'dask[distributed]'") from None
        # Dask's own INFO logging would bury the progress bar; its warnings still show.
        for name in ("distributed", "distributed.nanny", "distributed.scheduler", "distributed.worker"):
            logging.getLogger(name).setLevel(logging.ERROR)
        if self.scheduler is None:
            # One single-threaded process per core: the model and the fits are numpy on small
            # arrays and hold the GIL, so threads would not run them side by side.
            self.cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=True,
                                        dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR)
            self.client = Client(self.cluster)
            where = f"local cluster: {self.workers} worker process{'es' if self.workers > 1 else ''}"
        else:
            address = self.scheduler if "://" in self.scheduler else f"tcp://{self.scheduler}"
            try:
                self.client = Client(address, timeout=self.connect_timeout_s)
            except (OSError, TimeoutError) as exc:
                raise UserError(f"--scheduler {self.scheduler}: no Dask scheduler answers there ({exc})") from None
            n = len(self.client.scheduler_info().get("workers", {}))
            where = f"scheduler {address}: {n} worker{'s' if n != 1 else ''}"
            if n == 0:
                print(f"{self.command}: the scheduler has no workers yet; tasks wait until one joins", file=self.stream)
        print(f"{self.command}: {where}; {dashboard_note(self.client.dashboard_link)}", file=self.stream)
        return self

    def __exit__(self, *exc) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()

    @property
    def n_workers(self) -> int:
        return len(self.client.scheduler_info().get("workers", {})) if self.client else 0

    def run(self, fn: Callable, tasks: Iterable[Task], on_done: Callable[[Outcome], None], *,
            label: str = "campaign", key_prefix: str = "hil", progress: bool = True) -> list[Outcome]:
        """Submit every task, hand each outcome to on_done as soon as it arrives (progress=False:
        the caller draws its own bar, e.g. one over many runs)."""
        from distributed import as_completed

        tasks = list(tasks)
        if not tasks:
            return []
        futures = {}
        for t in tasks:
            # pure=False: a retry after a worker died must recompute, not look up a key.
            f = self.client.submit(run_guarded, fn, t.args, key=f"{key_prefix}-{t.id}", pure=False)
            futures[f.key] = (f, t)
        outcomes: list[Outcome] = []
        try:
            bar = Progress(label, len(tasks))
            bar.enabled = bar.enabled and progress
            with bar:
                for fut in as_completed([f for f, _ in futures.values()]):
                    task = futures[fut.key][1]
                    try:
                        r = fut.result()
                        out = Outcome(task, r["ok"], r.get("value"), r.get("error"), r["seconds"], r.get("cpu_s", 0.0),
                                      r["worker"], r["started"])
                    except Exception as exc:
                        out = Outcome(task, False, error=f"{type(exc).__name__}: {exc}".replace("\n", " "))
                    outcomes.append(out)
                    on_done(out)
                    fut.release()
                    bar.update(len(outcomes))
        except BaseException:
            for f, _ in futures.values():
                f.cancel()
            raise
        return outcomes


__all__ = ["Engine", "Outcome", "Task", "dashboard_note", "run_guarded"]
