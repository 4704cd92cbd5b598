"""hil campaign at scale: flights diagnosed on 1 and 2 local workers, and a 10,000-survey sweep.

    python bench/bench_campaign.py                       # 32 six-minute flights, 10,000 surveys
    python bench/bench_campaign.py --flights 8 --duration 120 --surveys 2000   # a smaller version
    python bench/bench_campaign.py --record              # also append the figures to bench/RESULTS.md

Diagnose: the flights are flown by the diagnosis's own harness (a library effect drawn at
random per flight, sensor noise), then `hil campaign diagnose` runs on a local cluster of 1
worker and of 2, wall clock each (the scale-up bar is >= 1.8x). Beside them: `hil diagnose`
alone on one flight (the command as a user runs it, its fits on 2 processes), the per-task
time inside the campaign, and the engine's own overhead per task (no-op tasks through the
same Engine). Sweep: `hil campaign sweep` of N lawnmower surveys over random currents and
heading gains; throughput in vehicle-minutes per second.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import append_results, machine  # noqa: E402

ENV = {**os.environ, "RERUN_ANALYTICS": "0"}
EFFECTS = ("none", "thruster_gain", "current", "buoyancy_offset", "tether_drag", "thruster_lag", "gyro_bias",
           "damping_scale")


def _fly(job: tuple[str, int, float, str]) -> str:
    from rov_hil.diagnose.harness import fly_hidden

    effect, seed, duration, path = job
    fly_hidden(effect, seed, path, duration_s=duration)
    return path


def fly_flights(n: int, duration_s: float, folder: Path) -> list[Path]:
    jobs = [(EFFECTS[i % len(EFFECTS)], 7000 + i, duration_s, str(folder / f"flight_{i:02d}.tlog")) for i in range(n)]
    with ProcessPoolExecutor(2) as pool:
        return [Path(p) for p in pool.map(_fly, jobs)]


def hil(*args, timeout=7200) -> tuple[subprocess.CompletedProcess, float]:
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "rov_hil.cli.main", *map(str, args)], capture_output=True, text=True,
                          env=ENV, cwd=ROOT, timeout=timeout)
    return proc, time.perf_counter() - t0


def _noop(i: int) -> int:
    return i


def engine_overhead(tasks: int = 200) -> dict:
    """Cluster start-up, and the round trip of a task that does nothing, through our Engine."""
    import io

    from rov_hil.campaign.engine import Engine, Task

    t0 = time.perf_counter()
    with Engine(workers=2, stream=io.StringIO()) as eng:
        started = time.perf_counter() - t0
        eng.run(_noop, [Task(str(i), (i,)) for i in range(5)], lambda o: None, key_prefix="warm")
        t1 = time.perf_counter()
        eng.run(_noop, [Task(str(i), (i,)) for i in range(tasks)], lambda o: None, key_prefix="noop")
        per_task = (time.perf_counter() - t1) / tasks
    return {"startup_s": started, "per_task_ms": 1000 * per_task, "tasks": tasks}


def diagnose_runs(flights: list[Path], tmp: Path) -> dict:
    res = {}
    for workers in (1, 2):
        out = tmp / f"campaign_{workers}"
        proc, wall = hil("campaign", "diagnose", *flights, "--out", out, "--workers", workers, "--no-rrd")
        if proc.returncode not in (0, 1):
            raise SystemExit(f"campaign with {workers} workers failed: {proc.stderr[-800:]}")
        recs = [json.loads(p.read_text()) for p in (out / ".campaign" / "done").glob("*.json")]
        task_s = [r["seconds"] for r in recs if r.get("ok")]
        cpu_s = [r.get("cpu_s", 0.0) for r in recs if r.get("ok")]
        inner_s = [r["row"]["diagnose_s"] for r in recs if r.get("ok")]
        res[workers] = {"wall_s": wall, "ok": len(task_s), "failed": sum(not r.get("ok") for r in recs),
                        "task_median_s": statistics.median(task_s), "task_sum_s": sum(task_s),
                        "inner_median_s": statistics.median(inner_s), "cpu_median_s": statistics.median(cpu_s),
                        "cpu_sum_s": sum(cpu_s), "stdout": proc.stdout.strip()}
        print(f"{workers} worker(s): {wall:.1f} s wall; {res[workers]['stdout']}", flush=True)
    alone, wall = hil("diagnose", flights[1], "--out", tmp / "alone", "--no-rrd")
    res["alone_s"] = wall
    res["alone_stdout"] = alone.stdout.strip()
    print(f"hil diagnose alone: {wall:.1f} s; {alone.stdout.strip()}", flush=True)
    return res


SWEEP = """
[sweep]
name = "survey against current and heading gain"
manoeuvre = "survey"
draw = "random"
samples = {n}
seed = 11
vehicles_per_task = {per}
duration_s = 240
kernel = "{kernel}"

[vary]
"current.east_m_s" = {{ min = -0.3, max = 0.3 }}
"current.north_m_s" = {{ min = -0.15, max = 0.15 }}
"controller.heading_kp" = {{ min = 2.0, max = 8.0 }}

[success]
max_cross_track_m = 0.5
max_time_s = 180
"""


def sweep_run(n: int, per: int, kernel: str, tmp: Path) -> dict:
    spec = tmp / f"sweep_{kernel}_{n}.toml"
    spec.write_text(textwrap.dedent(SWEEP.format(n=n, per=per, kernel=kernel)))
    out = tmp / f"sweep_{kernel}_{n}"
    proc, wall = hil("campaign", "sweep", spec, "--out", out, "--workers", 2)
    if proc.returncode != 0:
        raise SystemExit(f"sweep failed: {proc.stderr[-800:]}")
    recs = [json.loads(p.read_text()) for p in (out / ".campaign" / "done").glob("*.json")]
    minutes = sum(r["simulated_s"] for r in recs) / 60.0
    cpu = sum(r.get("cpu_s", 0.0) for r in recs)
    steps = sum(r["vehicle_steps"] for r in recs)
    size = sum(p.stat().st_size for p in (out / "parts").glob("*.parquet"))
    summary = (out / "summary.md").read_text()
    rate_line = next((line for line in summary.splitlines() if line.startswith("Success rate")), "")
    print(f"sweep {n} ({kernel}): {wall:.1f} s; {proc.stdout.strip()}", flush=True)
    return {
        "n": n,
        "kernel": kernel,
        "wall_s": wall,
        "vehicle_minutes": minutes,
        "vehicle_steps": steps,
        "vmin_per_s": minutes / wall,
        "vmin_per_cpu_s": minutes / max(cpu, 1e-9),
        "cpu_s": cpu,
        "steps_per_s": steps / wall,
        "tasks": len(recs),
        "task_median_s": statistics.median(r["seconds"] for r in recs),
        "bytes_per_row": size / n,
        "success": rate_line,
        "stdout": proc.stdout.strip(),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--flights", type=int, default=32)
    ap.add_argument("--duration", type=float, default=360.0, help="seconds per flight (default 360)")
    ap.add_argument("--surveys", type=int, default=10_000)
    ap.add_argument("--per-task", type=int, default=1250, help="surveys per sweep task (default 1250)")
    ap.add_argument("--no-diagnose", action="store_true")
    ap.add_argument("--no-sweep", action="store_true")
    ap.add_argument("--record", action="store_true")
    args = ap.parse_args()
    load0 = os.getloadavg()
    lines = []
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        ov = engine_overhead()
        lines.append(
            f"engine: local cluster of 2 workers up in {ov['startup_s']:.1f} s; a no-op task's round trip "
            f"{ov['per_task_ms']:.1f} ms ({ov['tasks']} tasks)"
        )
        print(lines[-1], flush=True)
        if not args.no_diagnose:
            t0 = time.perf_counter()
            flights = fly_flights(args.flights, args.duration, tmp)
            print(f"flew {len(flights)} flights of {args.duration:g} s in {time.perf_counter() - t0:.0f} s", flush=True)
            d = diagnose_runs(flights, tmp)
            one, two = d[1], d[2]
            lines += [
                f"diagnose: {args.flights} flights of {args.duration:g} s (effects drawn per flight from "
                f"{', '.join(EFFECTS)}), `hil campaign diagnose --no-rrd`",
                f"  1 worker:  {one['wall_s']:.1f} s wall, {one['ok']} diagnosed, {one['failed']} failed; task median "
                f"{one['task_median_s']:.1f} s wall, {one['cpu_median_s']:.1f} s CPU",
                f"  2 workers: {two['wall_s']:.1f} s wall, {two['ok']} diagnosed, {two['failed']} failed; task median "
                f"{two['task_median_s']:.1f} s wall, {two['cpu_median_s']:.1f} s CPU",
                f"  scale-up 1 -> 2 workers: {one['wall_s'] / two['wall_s']:.2f}x (bar 1.8x)",
                f"  per flight: {one['wall_s'] / args.flights:.1f} s of wall per flight on 1 worker, "
                f"{two['wall_s'] / args.flights:.1f} s on 2; in-task diagnosis median {one['inner_median_s']:.1f} s "
                f"(1 worker); `hil diagnose` alone on one flight (fits on 2 processes, start-up included): "
                f"{d['alone_s']:.1f} s",
                f"  campaign overhead per task (1 worker): task time - diagnosis time, median "
                f"{one['task_median_s'] - one['inner_median_s']:.2f} s; wall beyond the sum of task times: "
                f"{(one['wall_s'] - one['task_sum_s']) / args.flights:.2f} s per flight",
            ]
        if not args.no_sweep:
            from rov_hil.core.jit import HAVE_NUMBA

            kernel = "compiled" if HAVE_NUMBA else "auto"
            s = sweep_run(args.surveys, args.per_task, kernel, tmp)
            lines += [
                f"sweep: {s['n']} lawnmower surveys (4 x 10 m lanes; random current and heading gain) on the onboard "
                f"law (timed steering, budgeted relays, noisy sensors: what hil sim flies), "
                f"{s['tasks']} tasks on 2 workers, kernel {kernel}: {s['wall_s']:.1f} s wall, "
                f"{s['vehicle_minutes']:,.0f} vehicle-minutes: **{s['vmin_per_s']:,.1f} vehicle-minutes/s** "
                f"({s['steps_per_s']:,.0f} vehicle-steps/s); {s['vmin_per_cpu_s']:,.1f} vehicle-minutes per CPU second; "
                f"task median {s['task_median_s']:.1f} s; "
                f"{s['bytes_per_row']:.0f} bytes per result row; {s['success']}"
            ]
            print(lines[-1], flush=True)
    load1 = os.getloadavg()
    head = (
        f"machine: {machine()}; load average {load0[0]:.2f} at the start, {load1[0]:.2f} at the end "
        "(the machine is shared with other work)"
    )
    text = head + "\n\n" + "\n".join(lines)
    print("\n" + text)
    if args.record:
        append_results(
            f"\n## Campaigns (`python bench/bench_campaign.py"
            f"{'' if args.flights == 32 and args.duration == 360 else f' --flights {args.flights} --duration {args.duration:g}'}"
            f"{'' if args.surveys == 10_000 else f' --surveys {args.surveys}'}`), "
            f"{dt.date.today().isoformat()}\n\n```\n{text}\n```\n"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
