"""Link benchmarks: the telemetry plan's share of a 115200-baud line, and the latency from a
MANUAL_CONTROL written by the ground station to the SERVO_OUTPUT_RAW that reflects it.

    python bench/bench_link.py [--commands 1000] [--baud 115200] [--results bench/RESULTS.md]

Everything runs end to end: the emulated firmware as a subprocess on a pty pair, the ground
station through rov_hil.link.vehicle_link.VehicleLink and pyserial, the firmware pacing its UART to the baud.

Line share, computed: the telemetry plan's rates (rov_hil.sim.sensors.TELEMETRY_RATES_HZ)
times the mean frame size of each message as the firmware encodes it (MAVLink 2 trims
trailing zero bytes, so sizes depend on the values), 10 bits a byte. Measured: bytes of
vehicle frames received per second of the vehicle clock over a run. Room for commands and
parameters: a full parameter download during the measurement, with the telemetry the
firmware had to skip meanwhile (SYS_STATUS.drop_rate_comm).

Latency: each command flips the main relays between off and forward (x = 0 / 1000); t0 is
just before the write, t1 when the first SERVO_OUTPUT_RAW with the new state has been read
and decoded. Commands are spaced 70-100 ms (random), longer than the relay's 50 ms minimum
dwell, so every command is one relay change; the random spacing samples every phase of the
firmware's 5 ms loop and of its telemetry bursts. Bar: median and 99th percentile <= 30 ms.
"""

from __future__ import annotations

import argparse
import random
import statistics
import sys
import time
from collections import defaultdict
from datetime import UTC, datetime
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from _results import RESULTS, append_results, machine

from rov_hil.firmware_sim.board import Board
from rov_hil.link.frame_codec import message_name
from rov_hil.link.pty_pair import SimVehicle, collect
from rov_hil.link.vehicle_link import VehicleLink
from rov_hil.model import load_vehicle
from rov_hil.sim.sensors import TELEMETRY_RATES_HZ, TelemetryPlan
from rov_hil.telemetry import Attitude, ServoOutputRaw, SysStatus

BAR_MS = 30.0


def computed_share(baud: int, vehicle_s: float = 20.0) -> tuple[float, dict[str, float]]:
    """Share of the line by the plan, from the firmware's own frames (armed, driving)."""
    board = Board(load_vehicle())
    board.arm(0.0)
    sizes: dict[str, list[int]] = defaultdict(list)
    steps = int(vehicle_s / board.dt_s)
    for i in range(steps):
        board.pilot = board.pilot.__class__(600 if (i // 400) % 2 else -300, 0, 350, 200 if (i // 300) % 2 else 0)
        board.failsafes.pilot_input(board.t_s)
        board.failsafes.gcs_heartbeat(board.t_s)
        board.step()
        urgent, normal = board.telemetry()
        for rec in urgent + normal:
            sizes[message_name(rec)].append(len(board.codec.encode(rec)))
        board.urgent.clear()
    mean = {k: statistics.fmean(v) for k, v in sizes.items()}
    plan = TelemetryPlan()
    return plan.line_share(baud, {k: mean[k] for k in plan.rates_hz}), mean


def measured_share(baud: int, seconds: float) -> dict:
    """Bytes per vehicle second received from the firmware, and a parameter download's cost."""
    with SimVehicle(baud=baud) as sim:
        link = VehicleLink.open(sim.path, baud)
        try:
            link.wait_heartbeat(10)
            collect(link, 0.5)
            frames = collect(link, seconds)
            t_param = time.monotonic()
            params = link.param_list(timeout_s=20)
            t_param = time.monotonic() - t_param
            after = collect(link, 1.5)
        finally:
            link.close()
    vehicle = [f for f in frames if f.src_system == 1]
    att = [f for f in vehicle if isinstance(f.record, Attitude)]
    t0, t1 = att[0].record.time_boot_ms / 1000, att[-1].record.time_boot_ms / 1000
    i0, i1 = vehicle.index(att[0]), vehicle.index(att[-1])
    nbytes = sum(len(f.raw) for f in vehicle[i0 + 1:i1 + 1])
    rates = defaultdict(int)
    for f in vehicle[i0 + 1:i1 + 1]:
        rates[message_name(f.record)] += 1
    drops = [f.record.drop_rate_comm for f in after if isinstance(f.record, SysStatus) and f.src_system == 1]
    return {
        "bytes_per_s": nbytes / (t1 - t0),
        "share": nbytes * 10 / baud / (t1 - t0),
        "rates": {k: v / (t1 - t0) for k, v in sorted(rates.items())},
        "params": len(params),
        "param_s": t_param,
        "drop_after_params_pct": (max(drops) / 100) if drops else None,
    }


def latency(baud: int, commands: int, seed: int = 1) -> list[float]:
    rng = random.Random(seed)
    out: list[float] = []
    with SimVehicle(baud=baud) as sim:
        link = VehicleLink.open(sim.path, baud)
        try:
            link.wait_heartbeat(10)
            assert link.arm().result == 0
            x = 0
            link.manual_control(0, 0, 500, 0)
            collect(link, 0.3)
            for i in range(commands):
                x = 1000 if x == 0 else 0
                want = 1900 if x else 1500
                link.poll(0.0)  # drain before timing
                t0 = time.perf_counter()
                link.manual_control(x, 0, 500, 0)
                got = None
                deadline = t0 + 1.0
                while got is None and time.perf_counter() < deadline:
                    for f in link.poll(0.05):
                        r = f.record
                        if isinstance(r, ServoOutputRaw) and r.servo_us[0] == want and r.servo_us[1] == want:
                            got = time.perf_counter()
                            break
                if got is None:
                    raise RuntimeError(f"command {i}: no SERVO_OUTPUT_RAW with {want} within 1 s")
                out.append((got - t0) * 1000)
                # Keep the line honest: the rest of the gap is ordinary polling (telemetry flows).
                collect(link, rng.uniform(0.070, 0.100))
        finally:
            link.close()
    return out


def pct(values: list[float], q: float) -> float:
    s = sorted(values)
    k = (len(s) - 1) * q
    lo, hi = int(k), min(int(k) + 1, len(s) - 1)
    return s[lo] + (s[hi] - s[lo]) * (k - lo)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--commands", type=int, default=1000)
    ap.add_argument("--baud", type=int, default=115200)
    ap.add_argument("--seconds", type=float, default=8.0, help="line-share measurement length")
    ap.add_argument("--results", type=Path, default=RESULTS)
    ap.add_argument("--no-results", action="store_true")
    ap.add_argument("--note", default="", help="a remark appended under the results table")
    a = ap.parse_args()

    share, sizes = computed_share(a.baud)
    print(f"telemetry plan at {a.baud} baud, computed: {share * 100:.1f} % of the line "
          f"({share * a.baud / 10:.0f} B/s)")
    for name, rate in TELEMETRY_RATES_HZ.items():
        print(f"  {name:20s} {rate:5.1f} Hz x {sizes[name]:5.1f} B = {rate * sizes[name]:7.1f} B/s")
    m = measured_share(a.baud, a.seconds)
    print(f"measured over {a.seconds:g} s: {m['bytes_per_s']:.0f} B/s = {m['share'] * 100:.1f} % of the line")
    print("  rates per vehicle second: " + ", ".join(f"{k} {v:.1f}" for k, v in m["rates"].items()))
    drop = m["drop_after_params_pct"]
    print(f"  parameter download: {m['params']} parameters in {m['param_s']:.2f} s; telemetry skipped meanwhile: "
          f"{'n/a' if drop is None else f'{drop:.1f} %'}")

    t = time.monotonic()
    lat = latency(a.baud, a.commands)
    took = time.monotonic() - t
    med, p99, worst = statistics.median(lat), pct(lat, 0.99), max(lat)
    ok = med <= BAR_MS and p99 <= BAR_MS
    print(f"MANUAL_CONTROL -> SERVO_OUTPUT_RAW over {len(lat)} commands ({took:.0f} s): median {med:.1f} ms, "
          f"p90 {pct(lat, 0.9):.1f} ms, p99 {p99:.1f} ms, max {worst:.1f} ms, min {min(lat):.1f} ms "
          f"-> {'meets' if ok else 'MISSES'} the {BAR_MS:g} ms bar")

    if not a.no_results:
        fits = share < 0.8
        section = f"""
## Link: line share and command latency (bench/bench_link.py)

{datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")}; {machine()}; {a.baud} baud, emulated firmware on a pty pair, ground station through pyserial.

| figure | value | bar | verdict |
|---|---|---|---|
| telemetry plan, computed | {share * 100:.1f} % of the line ({share * a.baud / 10:.0f} B/s) | leaves room for commands and parameters | {"ok" if fits else "MISS"} |
| telemetry plan, measured | {m["share"] * 100:.1f} % ({m["bytes_per_s"]:.0f} B/s per vehicle second) | | {"ok" if m["share"] < 0.8 else "MISS"} |
| parameter download during telemetry | {m["params"]} parameters in {m["param_s"]:.2f} s, telemetry skipped {"n/a" if drop is None else f"{drop:.1f} %"} | | ok |
| MANUAL_CONTROL -> SERVO_OUTPUT_RAW, median | {med:.1f} ms | <= {BAR_MS:g} ms | {"ok" if med <= BAR_MS else "MISS"} |
| same, 99th percentile ({len(lat)} commands) | {p99:.1f} ms (p90 {pct(lat, 0.9):.1f}, max {worst:.1f}, min {min(lat):.1f}) | <= {BAR_MS:g} ms | {"ok" if p99 <= BAR_MS else "MISS"} |
"""
        if a.note:
            section += f"\n{a.note}\n"
        append_results(section, a.results)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
