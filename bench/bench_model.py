"""Vehicle-steps per second of the model, against Fossen's Python Vehicle Simulator in the same run.

    python bench/bench_model.py --peer /path/to/PythonVehicleSimulator [--record]

The peer is an extracted copy of cybergalactic/PythonVehicleSimulator (not a package on the
registry, never part of this repository); its step is the REMUS 100's `dynamics` plus
`attitudeEuler`, as its own main loop calls them. Without --peer the bench says so and
prints our figures alone.

Everything runs in this one process, pinned to one core, and the contenders are measured in
alternating rounds (best of each, and the median of the per-round ratios), so a busy
neighbour on a shared machine slows both alike. Ours: one vehicle (RK4 on Python floats;
the full chain of relays, thrust law, lag and RK4), and a batch of 1024 with the full chain
on numpy and, when numba is installed, on the compiled kernel (rov_hil.model.batch_kernel).
Bar: the batch of 1024 with the full chain >= 400x the peer's step.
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

from rov_hil.model import (
    Simulator,
    batch_kernel,
    initial_state,
    load_vehicle,
    plant_params,
    rk4_step,
    rk4_step_batch,
)
from rov_hil.model.batch_chain import BatchPlant, RelayBankBatch

BAR_BATCH_OVER_PEER = 400.0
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

    # demands that keep every relay switching (time-proportioning at part demand)
    rng = np.random.default_rng(1)
    demands = rng.uniform(-0.9, 0.9, (3, N_BATCH))

    def chain_setup():
        plant = BatchPlant(vehicle, N_BATCH)
        relays = RelayBankBatch(3, N_BATCH, min_dwell_s=vehicle.min_dwell_s, switch_delay_s=vehicle.switch_delay_s)
        return plant, relays, np.array(xb)

    np_state = {"k": 0}
    plant_np, relays_np, x_np = chain_setup()

    def batch_chain(n=200):
        nonlocal x_np
        k0 = np_state["k"]
        for i in range(k0, k0 + n):
            t = i * DT_S
            relays_np.command(t, demands)
            x_np = plant_np.step(x_np, relays_np.contacts(t), DT_S)
        np_state["k"] = k0 + n

    out["single RK4"] = (20000, single)
    out["single chain"] = (10000, single_chain)
    out["batch RK4"] = (200 * N_BATCH, batch_rk4)
    out["batch chain numpy"] = (200 * N_BATCH, batch_chain)
    if batch_kernel.available():
        plant_c, relays_c, x_c = chain_setup()
        t0 = time.perf_counter()
        x_c = batch_kernel.run_chain(plant_c, relays_c, x_c, demands, 0, DT_S, 1)
        notes.append(f"compiled kernel: compiled in {time.perf_counter() - t0:.1f} s (once per process)")
        c_state = {"k": 1, "x": x_c}

        def batch_chain_compiled(n=1000):
            # the demands held for 4 steps per call, as the survey's 50 Hz autopilot holds them
            for _j in range(n // 4):
                c_state["x"] = batch_kernel.run_chain(plant_c, relays_c, c_state["x"], demands, c_state["k"], DT_S, 4)
                c_state["k"] += 4

        out["batch chain compiled"] = (1000 * N_BATCH, batch_chain_compiled)
    else:
        notes.append("compiled kernel: not measured (numba not installed: pip install numba)")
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
              "batch chain numpy": f"batch of {N_BATCH}, relays + thrust + lag + RK4 (numpy)",
              "batch chain compiled": f"batch of {N_BATCH}, relays + thrust + lag + RK4 (compiled kernel)"}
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
            if name.startswith("batch chain"):
                ok = min(best[name] / best["peer"], paired) >= BAR_BATCH_OVER_PEER
                verdict.append(f"{label}: {min(best[name] / best['peer'], paired):.0f}x the peer "
                               f"(bar {BAR_BATCH_OVER_PEER:.0f}x): {'pass' if ok else 'miss'}")
        table.append(f"| {label} | {best[name]:,.0f} | {med:,.0f} | {ratio} |")
    text = "\n".join(lines + [""] + table + [""] + verdict)
    print(text)
    if args.record:
        append_results(f"\n## Model step rate against the peer (`python bench/bench_model.py --peer PATH`), "
                       f"{dt.date.today().isoformat()}\n\n{text}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
