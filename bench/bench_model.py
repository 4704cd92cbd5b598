"""Vehicle-steps per second of the model, against Fossen's Python Vehicle Simulator in the same run.

    python bench/bench_model.py --peer /path/to/PythonVehicleSimulator [--record]

The peer is an extracted copy of cybergalactic/PythonVehicleSimulator (not a package on the
registry, never part of this repository); its step is the REMUS 100's `dynamics` plus
`attitudeEuler`, as its own main loop calls them. Without --peer the bench says so and
prints our figures alone.

Everything runs in this one process, pinned to one core, and the contenders are measured in
alternating rounds (best of each, and the median of the per-round ratios), so a busy
neighbour on a shared machine slows both alike. Ours: one vehicle (RK4 on Python floats;
the full chain of relays, thrust law, lag and RK4: Simulator.step), a batch of 1024 on numpy
RK4, and a batch of 1024 with the whole onboard law in the loop (rov_hil.sim.batch.fly_task:
the survey's AUTO mode with the timed steering, navigation, the noisy sensor suite at the
telemetry plan's rates, the budgeted synchronous relay bank, thrust law, lag and RK4, set-up
included), compiled with numba. Bar: that batch >= 1,000x the peer's step.

The roofline: about 1,000 flops a vehicle-step (four evaluations of the rate function and the
RK4 sums, mostly multiply-adds) against a core's ~40 G double flops/s with AVX2 FMA: ~40 M
vehicle-steps/s a core.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

sys.path.insert(0, str(Path(__file__).resolve().parent))
import numpy as np
from _results import append_results, machine

from rov_hil.core.jit import HAVE_NUMBA
from rov_hil.model import Simulator, initial_state, load_vehicle, plant_params, rk4_step, rk4_step_batch
from rov_hil.sim.batch import fly_task

BAR_BATCH_OVER_PEER = 1000.0
ROOFLINE_STEPS_PER_S = 40e6  # a core, ~1,000 flops a step (the docstring)
LAW_FLIGHT_S = 20.0  # of survey per call: no vehicle finishes, so all 1024 fly every step
N_BATCH = 1024
DT_S = 0.005


def load_peer(path: Path):
    """The peer's REMUS 100 and attitudeEuler from an extracted copy; ImportError if not there."""
    src = path / "src"
    sys.path.insert(0, str(src if src.is_dir() else path))
    from python_vehicle_simulator.lib.gnc import attitudeEuler
    from python_vehicle_simulator.vehicles.remus100 import remus100

    return remus100, attitudeEuler


def contenders(peer_path: Path | None) -> tuple[dict, list[str]]:
    """name -> (work per call, fn)."""
    notes = []
    vehicle = load_vehicle()
    p = plant_params(vehicle)
    tau = [7.46, 0.0, 1.0, 0.0, 0.0, 0.3]
    out = {}

    if peer_path is not None:
        remus100, attitude_euler = load_peer(peer_path)
        auv = remus100()  # step inputs: stern planes, rudder and propeller (its default)
        u_control = auv.stepInput(10.0)
        state = {"eta": np.array([0, 0, 0, 0, 0, 0], float), "nu": auv.nu.copy(), "u": auv.u_actual.copy()}

        def peer(n=2000):
            eta, nu, u_actual = state["eta"].copy(), state["nu"].copy(), state["u"].copy()
            for _ in range(n):
                nu, u_actual = auv.dynamics(eta, nu, u_actual, u_control, 0.02)
                eta = attitude_euler(eta, nu, 0.02)

        out["peer"] = (2000, peer)

    def single(n=20000):
        x = initial_state((0, 0, 2), (0.1, 0.05, 0.3), (0.3, 0.01, 0.02, 0.05, 0.02, 0.1))
        for _ in range(n):
            x = rk4_step(x, tau, DT_S, p)

    sim = Simulator(vehicle, state=initial_state((0, 0, 2)))
    sim.set_demands([0.6, 0.3, -0.2])

    def single_chain(n=10000):
        for _ in range(n):
            sim.step()

    xb = np.array([initial_state((0, 0, 2), (0.1, 0.05, 0.3), (0.3, 0.01, 0.02, 0.05, 0.02, 0.1))] * N_BATCH).T
    taub = np.tile(np.array(tau)[:, None], (1, N_BATCH))

    def batch_rk4(n=200):
        x = xb
        for _ in range(n):
            x = rk4_step_batch(x, taub, DT_S, p)

    out["single RK4"] = (20000, single)
    out["single chain"] = (10000, single_chain)
    out["batch RK4"] = (200 * N_BATCH, batch_rk4)
    if HAVE_NUMBA:
        seeds = list(range(N_BATCH))
        t0 = time.perf_counter()
        fly_task("survey", vehicle, seeds=seeds, duration_s=0.1, kernel="compiled")
        notes.append(f"onboard law: loaded or compiled in {time.perf_counter() - t0:.1f} s (once per process)")
        work = fly_task("survey", vehicle, seeds=seeds, duration_s=LAW_FLIGHT_S, kernel="compiled").vehicle_steps

        def batch_law(n=None):
            fly_task("survey", vehicle, seeds=seeds, duration_s=LAW_FLIGHT_S, kernel="compiled")

        out["batch law"] = (work, batch_law)
    else:
        notes.append("onboard law batch: not measured (numba not installed: pip install numba)")
    return out, notes


def measure(cands: dict, rounds: int) -> dict[str, list[float]]:
    """Rates per round, contenders interleaved within each round."""
    rates: dict[str, list[float]] = {k: [] for k in cands}
    for _name, (_, fn) in cands.items():  # warm-up (first-call costs out of the figures)
        fn()
    for _ in range(rounds):
        for name, (work, fn) in cands.items():
            t0 = time.perf_counter()
            fn()
            rates[name].append(work / (time.perf_counter() - t0))
    return rates


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--peer", type=Path, default=None, metavar="PATH",
                    help="an extracted copy of cybergalactic/PythonVehicleSimulator")
    ap.add_argument("--rounds", type=int, default=7, help="measurement rounds (default 7)")
    ap.add_argument("--core", type=int, default=None, help="the core to pin to (default: the last one)")
    ap.add_argument("--record", action="store_true", help="append the figures to bench/RESULTS.md")
    args = ap.parse_args()
    core = args.core if args.core is not None else max(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {core})
    peer = None
    if args.peer is None:
        print("peer: not measured: give --peer PATH (an extracted copy of cybergalactic/PythonVehicleSimulator); "
              "the ratios against it are left out")
    elif not args.peer.exists():
        print(f"bench_model: --peer {args.peer}: no such folder", file=sys.stderr)
        return 2
    else:
        peer = args.peer
    try:
        cands, notes = contenders(peer)
    except ImportError as exc:
        print(f"bench_model: --peer {args.peer}: not a copy of PythonVehicleSimulator ({exc})", file=sys.stderr)
        return 2
    load0 = os.getloadavg()
    rates = measure(cands, args.rounds)
    load1 = os.getloadavg()
    best = {k: max(v) for k, v in rates.items()}
    lines = [f"machine: {machine()}; pinned to core {core}; {args.rounds} interleaved rounds; "
             f"load average {load0[0]:.2f} -> {load1[0]:.2f} (the machine is shared)"]
    lines += notes
    labels = {"peer": "peer: PythonVehicleSimulator REMUS 100 dynamics + attitudeEuler",
              "single RK4": "single vehicle, RK4 step (Python floats)",
              "single chain": "single vehicle, relays + thrust + lag + RK4 (Simulator.step)",
              "batch RK4": f"batch of {N_BATCH}, RK4 (numpy)",
              "batch law": f"batch of {N_BATCH}, the onboard law + sensors + relays + thrust + lag + RK4 "
                           "(survey, compiled)"}
    table = ["| figure | best (vehicle-)steps/s | median | x peer (best / median of round ratios) |",
             "|---|---|---|---|"]
    verdict = []
    for name, label in labels.items():
        if name not in best:
            continue
        med = statistics.median(rates[name])
        ratio = ""
        if "peer" in best and name != "peer":
            paired = statistics.median(a / b for a, b in zip(rates[name], rates["peer"]))
            ratio = f"{best[name] / best['peer']:.1f}x / {paired:.1f}x"
            if name == "batch law":
                ok = min(best[name] / best["peer"], paired) >= BAR_BATCH_OVER_PEER
                verdict.append(f"{label}: {min(best[name] / best['peer'], paired):.0f}x the peer "
                               f"(bar {BAR_BATCH_OVER_PEER:.0f}x): {'pass' if ok else 'miss'}")
        table.append(f"| {label} | {best[name]:,.0f} | {med:,.0f} | {ratio} |")
    if "batch law" in best:
        verdict.append(f"{labels['batch law']}: {best['batch law'] / ROOFLINE_STEPS_PER_S:.1%} of the roofline "
                       f"(~{ROOFLINE_STEPS_PER_S / 1e6:.0f} M vehicle-steps/s a core)")
    text = "\n".join(lines + [""] + table + [""] + verdict)
    print(text)
    if args.record:
        append_results(f"\n## Model step rate against the peer (`python bench/bench_model.py --peer PATH`), "
                       f"{dt.date.today().isoformat()}\n\n{text}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
