"""Emulated-firmware benchmarks: how much faster than real time it runs with --speed, and how
much of a core it leaves idle when it keeps real time.

    python bench/bench_firmware.py [--seconds 10] [--results bench/RESULTS.md]

Both run the real thing: `python -m rov_hil.firmware_sim` on a pty pair, a ground station reading
every frame through rov_hil.link.vehicle_link.VehicleLink (so the firmware's writes are consumed as on a
real link), the vehicle armed and driven with MANUAL_CONTROL (relays switching, the model
moving), GCS heartbeats at 1 Hz of the vehicle clock.

- Speed: --speed 20 must be kept (achieved = vehicle seconds / wall seconds from the
  firmware's own statistics, and the telemetry still complete: 50 ATTITUDE per vehicle
  second); then --speed 1000 shows the ceiling (the loop runs flat out).
- Idle at 1x: the firmware process's CPU time (user + system, from its own process_time)
  over the wall time; the bar is >= 80 % of one core idle.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from _results import RESULTS, append_results, machine

from rov_hil.link.pty_pair import SimVehicle, collect
from rov_hil.link.vehicle_link import VehicleLink
from rov_hil.telemetry import Attitude

SPEED_BAR = 20.0
IDLE_BAR = 0.80


def run(speed: float, seconds: float) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        stats_path = Path(tmp) / "stats.json"
        sim = SimVehicle(speed=speed, stats_json=stats_path)
        sim.start()
        link = VehicleLink.open(sim.path, sim.baud, heartbeat_period_s=1.0 / speed)
        try:
            link.wait_heartbeat(10)
            assert link.arm().result == 0
            t0 = time.monotonic()
            frames = []
            k = 0
            while time.monotonic() - t0 < seconds:
                # Drive: forward, turn, dive, in turns (relays switching, the model busy).
                k += 1
                x, z, r = [(1000, 500, 0), (500, 300, 400), (0, 800, -1000)][(k // 40) % 3]
                frames += collect(link, min(0.05, 1.0 / speed), manual=(x, 0, z, r))
            health = link.health()
        finally:
            link.close()
            sim.stop()
        stats = json.loads(stats_path.read_text())
    att = [f.record.time_boot_ms for f in frames if isinstance(f.record, Attitude)]
    span = (att[-1] - att[0]) / 1000.0 if len(att) > 1 else 0.0
    stats["attitude_per_vehicle_s"] = (len(att) - 1) / span if span else 0.0
    stats["link_lost"] = health.lost
    return stats


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="wall seconds per run")
    ap.add_argument("--results", type=Path, default=RESULTS)
    ap.add_argument("--no-results", action="store_true")
    ap.add_argument("--note", default="", help="a remark appended under the results table")
    a = ap.parse_args()

    rows = []
    for speed in (SPEED_BAR, 1000.0):
        s = run(speed, a.seconds)
        rows.append((speed, s))
        print(f"--speed {speed:g}: achieved {s['achieved_speed']:.1f}x ({s['vehicle_s']:.1f} vehicle s in "
              f"{s['wall_s']:.1f} s), cpu {s['cpu_s'] / s['wall_s'] * 100:.0f} % of a core, "
              f"ATTITUDE {s['attitude_per_vehicle_s']:.1f} per vehicle s, telemetry skipped {s['tx_skipped']}, "
              f"link loss {s['link_lost']}")
    one = run(1.0, a.seconds)
    idle = 1.0 - one["cpu_s"] / one["wall_s"]
    print(f"--speed 1: achieved {one['achieved_speed']:.3f}x, cpu {one['cpu_s']:.2f} s in {one['wall_s']:.1f} s "
          f"-> {idle * 100:.1f} % of one core idle ({one['wakeups'] / one['wall_s']:.0f} wake-ups/s)")

    s20 = rows[0][1]
    speed_ok = s20["achieved_speed"] >= SPEED_BAR * 0.98 and abs(s20["attitude_per_vehicle_s"] - 50) < 2
    idle_ok = idle >= IDLE_BAR and abs(one["achieved_speed"] - 1.0) < 0.01
    ceiling = rows[1][1]
    print(f"speed >= {SPEED_BAR:g}x: {'meets' if speed_ok else 'MISSES'}; idle >= {IDLE_BAR * 100:.0f} %: "
          f"{'meets' if idle_ok else 'MISSES'}; ceiling {ceiling['achieved_speed']:.0f}x")
    if not a.no_results:
        section = f"""
## Emulated firmware: speed and idle (bench/bench_firmware.py)

{datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")}; {machine()}; {a.seconds:g} s wall per run, armed and driven, a ground station reading every frame.

| run | achieved | firmware CPU | telemetry | bar | verdict |
|---|---|---|---|---|---|
| --speed 20 | {s20["achieved_speed"]:.1f}x | {s20["cpu_s"] / s20["wall_s"] * 100:.0f} % of a core | {s20["attitude_per_vehicle_s"]:.1f} ATTITUDE per vehicle s, {s20["tx_skipped"]} skipped | >= 20x | {"ok" if speed_ok else "MISS"} |
| --speed 1000 (ceiling) | {ceiling["achieved_speed"]:.1f}x | {ceiling["cpu_s"] / ceiling["wall_s"] * 100:.0f} % of a core | {ceiling["attitude_per_vehicle_s"]:.1f} per vehicle s | (flat out) | - |
| --speed 1 | {one["achieved_speed"]:.3f}x | {one["cpu_s"] / one["wall_s"] * 100:.1f} % of a core ({one["wakeups"] / one["wall_s"]:.0f} wake-ups/s) | {one["attitude_per_vehicle_s"]:.1f} per vehicle s | >= 80 % of a core idle | {"ok" if idle_ok else "MISS"} ({idle * 100:.1f} % idle) |
"""
        if a.note:
            section += f"\n{a.note}\n"
        append_results(section, a.results)
    return 0 if (speed_ok and idle_ok) else 1


if __name__ == "__main__":
    sys.exit(main())
