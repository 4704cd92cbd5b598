"""How fast and how honest the identification fits are: run `python bench/bench_identify.py`.

Prints the time of a thrust fit and a drag fit at bench/tank sizes, the accuracy of the
recovered coefficients, and the measured coverage of the 95% intervals over many seeded
synthetic datasets (it should be close to 0.95).
"""

from __future__ import annotations

import time

import numpy as np

from rov_hil.identify.drag import fit_drag_axis
from rov_hil.identify.thrust import fit_thrust, thrust_law_N


def _bench(n: int, noise: float, seed: int):
    rng = np.random.default_rng(seed)
    volts = np.linspace(-12.0, 12.0, n)
    thrust = thrust_law_N(volts, 0.373, 2.0, 0.8)
    return volts, thrust + rng.normal(0.0, noise, n)


def _tank(n: int, noise: float, seed: int):
    rng = np.random.default_rng(seed)
    speed = np.linspace(0.05, 1.0, n)
    force = 1.0 * speed + 10.88 * speed**2
    return speed, force + rng.normal(0.0, noise * force.max(), n)


def _time(fn, repeat: int) -> float:
    start = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - start) / repeat


def main() -> None:
    for n in (25, 100, 1000):
        data = _bench(n, 0.03, 0)
        print(f"thrust fit, {n:5d} points: {1e3 * _time(lambda data=data: fit_thrust(*data), 20):7.2f} ms")
    for n in (12, 40, 1000):
        data = _tank(n, 0.01, 0)
        print(f"drag fit,   {n:5d} points: {1e3 * _time(lambda data=data: fit_drag_axis(*data, 'surge'), 200):7.3f} ms")

    trials = 1000
    truth = np.array([0.373, 2.0, 0.8])
    hits, errors = np.zeros(3), []
    for seed in range(trials):
        fit = fit_thrust(*_bench(49, 0.03, seed))
        est = [fit.k_N_per_V, fit.deadband_V, fit.reverse_ratio]
        hits += [e.contains(t) for e, t in zip(est, truth)]
        errors.append([abs(e.value / t - 1) for e, t in zip(est, truth)])
    worst = np.max(errors, axis=0)
    print(
        f"thrust, 49 points, 0.03 N noise, {trials} benches: coverage k {hits[0] / trials:.3f},"
        f" deadband {hits[1] / trials:.3f}, reverse {hits[2] / trials:.3f};"
        f" worst error k {100 * worst[0]:.2f}%, deadband {100 * worst[1]:.2f}%, reverse {100 * worst[2]:.2f}%"
    )
    hits, errors = np.zeros(2), []
    for seed in range(trials):
        fit = fit_drag_axis(*_tank(30, 0.01, seed), "surge")
        hits += [fit.linear.contains(1.0), fit.quadratic.contains(10.88)]
        errors.append([abs(fit.linear.value - 1.0), abs(fit.quadratic.value / 10.88 - 1)])
    worst = np.max(errors, axis=0)
    print(
        f"drag, 30 points, 1% noise, {trials} tanks: coverage Xu {hits[0] / trials:.3f}, Xuu {hits[1] / trials:.3f};"
        f" worst error Xu {100 * worst[0]:.1f}%, Xuu {100 * worst[1]:.2f}%"
    )


if __name__ == "__main__":
    main()
