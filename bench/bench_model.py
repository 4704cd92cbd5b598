"""Vehicle-steps per second of the full 6-DOF RK4 step: one vehicle, and a batch of 1024.

Run: python bench/bench_model.py. Single-threaded by construction (numpy elementwise ops
on (N,) rows do not use threads); the figure is the best of several repeats to damp the
noise of a shared machine. The public peer, Fossen's Python Vehicle Simulator, steps its
6-DOF REMUS 100 at about 4,700 Euler steps/s on a machine like this.
"""

from __future__ import annotations

import os
import platform
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from hil.model import Simulator, initial_state, load_vehicle, plant_params, rk4_step, rk4_step_batch  # noqa: E402


def best_rate(fn, work: int, repeats: int = 5) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return work / best


def main() -> None:
    vehicle = load_vehicle()
    p = plant_params(vehicle)
    tau = [7.46, 0.0, 1.0, 0.0, 0.0, 0.3]

    def single(n=20000):
        x = initial_state((0, 0, 2), (0.1, 0.05, 0.3), (0.3, 0.01, 0.02, 0.05, 0.02, 0.1))
        for _ in range(n):
            x = rk4_step(x, tau, 0.005, p)

    sim = Simulator(vehicle, state=initial_state((0, 0, 2)))
    sim.set_demands([0.6, 0.3, -0.2])

    def full_chain(n=20000):
        for _ in range(n):
            sim.step()

    n_batch = 1024
    xb = np.array([initial_state((0, 0, 2), (0.1, 0.05, 0.3), (0.3, 0.01, 0.02, 0.05, 0.02, 0.1))] * n_batch).T
    taub = np.tile(np.array(tau)[:, None], (1, n_batch))

    def batch(n=400):
        x = xb
        for _ in range(n):
            x = rk4_step_batch(x, taub, 0.005, p)

    r_single = best_rate(single, 20000)
    r_chain = best_rate(full_chain, 20000)
    r_batch = best_rate(batch, 400 * n_batch)
    print(f"machine: {platform.node()} {platform.machine()} {os.cpu_count()} cores, Python {platform.python_version()}")
    print(f"single-vehicle RK4 step:              {r_single:12,.0f} steps/s   (bar 10,000)")
    print(f"single vehicle, relays+thrust+RK4:    {r_chain:12,.0f} steps/s")
    print(f"batch of {n_batch}, RK4:                   {r_batch:12,.0f} vehicle-steps/s (bar 1,000,000)")
    print(f"ratio batch/single:                   {r_batch / r_single:12.1f}x")
    print(f"ratio single / Fossen PVS (4,700/s):  {r_single / 4700:12.1f}x (peer figure from NOTES.md, not re-measured)")


if __name__ == "__main__":
    main()
