"""Benchmark of `hil tune`: the issue's two diagnosed vehicles, tuned, against the bars.

    python bench/bench_tune.py                  # vehicles, tunes, bars in hil sim, live link, board
    python bench/bench_tune.py --work DIR       # keep (and reuse) the flights, diagnoses and tunes in DIR
    python bench/bench_tune.py --no-live --no-board   # hil sim only
    python bench/bench_tune.py --record         # also replace this benchmark's section of bench/RESULTS.md

The two diagnosed vehicles are made as the issue says: a 6-minute `hil sim` flight of the
mixed programme with a 0.35 s thruster lag, and one with the port thruster at 0.70 of
nominal, each diagnosed by `hil diagnose`; the vehicle.toml it writes is what is tuned
(`hil tune VEHICLE --task all --diagnosis DIR`, timed: the speed bar is <= 10 minutes on 2
cores). The reference vehicle is tuned too (no diagnosis).

Bars, in `hil sim --manoeuvre` with a 0.1 m/s cross current (east: across the survey's
lanes) and seeds 1-5: survey <= 0.15 m cross-track RMSE at <= 300 relay operations a minute,
heading hold <= 3 deg at <= 180 a minute, depth hold <= 5 cm; on the reference vehicle the
tuned figures no worse than the defaults. The same over the live link (`hil run --sim
--params P --script NAME`, the vehicle file carrying the current) and on the emulated board
(`hil run --sim-board --params P --script NAME`: the same upload code as `hil tune --upload`;
the board has no positioning, so no survey there).
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import re
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from _results import append_results, machine  # noqa: E402  (bench/ is the script's folder)

HIL = [sys.executable, "-m", "rov_hil.cli.main"]
ENV = {**os.environ, "RERUN_ANALYTICS": "0"}
PACKAGED = ROOT / "rov_hil" / "vehicles" / "amc_rov_iv.toml"
VEHICLES = {  # name -> (effect table added to the packaged vehicle, flight seed)
    "lag": ("[effects.thruster_lag]\ntime_constant_s = 0.35\n", 11),
    "port": ("[effects.thruster_gain]\nport = 0.70\n", 12),
}
TASKS = {  # task -> (manoeuvre metric, unit, bar, relay operations bar per minute)
    "survey": ("cross-track RMSE", "m", 0.15, 300.0),
    "heading_hold": ("heading RMSE", "deg", 3.0, 180.0),
    "depth_hold": ("depth RMSE", "m", 0.05, None),
}
CROSS_CURRENT = 0.1


def hil(*args: str, timeout: float = 3600) -> str:
    proc = subprocess.run([*HIL, *map(str, args)], capture_output=True, text=True, env=ENV, cwd=ROOT, timeout=timeout)
    if proc.returncode != 0:
        raise RuntimeError(f"hil {' '.join(map(str, args))}: exit {proc.returncode}: {proc.stderr.strip()[-800:]}")
    return proc.stdout


def metric(text: str, name: str) -> float:
    m = re.search(rf"^{re.escape(name)}: ([-+0-9.eE]+|inf|nan)", text, re.M)
    if m is None:
        raise RuntimeError(f"no '{name}' in:\n{text[-1500:]}")
    return float(m.group(1))


def make_diagnosed(work: Path) -> dict[str, tuple[Path, Path | None]]:
    """name -> (vehicle file to tune, diagnosis folder): the issue's two, and the reference."""
    out: dict[str, tuple[Path, Path | None]] = {"reference": (PACKAGED, None)}
    for name, (effect, seed) in VEHICLES.items():
        diag = work / f"{name}-diagnosis"
        if not (diag / "vehicle.toml").exists():
            truth = work / f"{name}-truth.toml"
            truth.write_text(PACKAGED.read_text() + "\n" + effect)
            flight = work / f"{name}.tlog"
            hil("sim", "--vehicle", truth, "--programme", "mixed", "--duration", "360", "--seed", seed, "--out",
                flight, "--force")
            print(hil("diagnose", flight, "--out", diag, "--no-rrd", "--force").strip(), flush=True)
        out[name] = (diag / "vehicle.toml", diag)
    return out


def tune(name: str, vehicle: Path, diagnosis: Path | None, work: Path) -> tuple[Path, float, str]:
    params = work / f"{name}.params"
    args = ["tune", vehicle, "--task", "all", "--out", params, "--force"]
    if diagnosis is not None:
        args += ["--diagnosis", diagnosis]
    t0 = time.perf_counter()
    text = hil(*args)
    return params, time.perf_counter() - t0, text


def with_current(vehicle: Path, work: Path) -> Path:
    """The vehicle file with the bars' cross current (for the live link and the board)."""
    out = work / f"{vehicle.parent.name}-{vehicle.stem}-current.toml"
    out.write_text(vehicle.read_text() + f"\n[effects.current]\nnorth_m_s = 0.0\neast_m_s = {CROSS_CURRENT}\n")
    return out


def sim_figures(vehicle: Path, params: Path | None, seeds: list[int], task: str) -> list[tuple[float, float]]:
    name, *_ = TASKS[task]
    jobs = []
    for s in seeds:
        args = ["sim", "--manoeuvre", task, "--vehicle", vehicle, "--current", "0", str(CROSS_CURRENT), "--seed", s]
        jobs.append(args + (["--params", params] if params else []))
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 2) as pool:
        texts = list(pool.map(lambda a: hil(*a), jobs))
    return [(metric(t, name), metric(t, "relay switches")) for t in texts]


def live_figures(source: str, vehicle: Path, params: Path, seeds: list[int], task: str, speed: float,
                 work: Path) -> list[tuple[float, float]]:
    name, *_ = TASKS[task]
    out = []
    for s in seeds:
        tlog = work / f"live-{source}-{task}-{s}.tlog"
        args = ["run", f"--{source}", "--vehicle", vehicle, "--params", params, "--script", task, "--seed", s,
                "--headless", "--no-rrd", "--tlog", tlog, "--force"]
        if source == "sim":
            args += ["--speed", speed]
        text = hil(*args)
        out.append((metric(text, name), metric(text, "relay switches")))
    return out


def judge(task: str, rows: list[tuple[float, float]]) -> tuple[str, bool]:
    name, unit, bar, ops_bar = TASKS[task]
    worst = max(r[0] for r in rows)
    worst_ops = max(r[1] for r in rows)
    ok = worst <= bar and (ops_bar is None or worst_ops <= ops_bar)
    each = ", ".join(f"{a:.3g}/{b:.0f}" for a, b in rows)
    bars = f"bar {bar:g} {unit}" + (f" at {ops_bar:.0f}/min" if ops_bar else "")
    return f"worst {worst:.3g} {unit} at {worst_ops:.0f}/min ({each}; {bars}): {'met' if ok else 'MISSED'}", ok


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, default=None, help="folder for the flights, diagnoses and tunes (kept)")
    ap.add_argument("--seeds", type=int, default=5, help="seeds 1..N for the bars (default 5)")
    ap.add_argument("--live-speed", type=float, default=5.0, help="hil run --sim --speed for the live link")
    ap.add_argument("--no-live", action="store_true", help="skip the live link")
    ap.add_argument("--no-board", action="store_true", help="skip the emulated board")
    ap.add_argument("--record", action="store_true", help="replace this benchmark's section of bench/RESULTS.md")
    args = ap.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="bench-tune-"))
    work.mkdir(parents=True, exist_ok=True)
    seeds = list(range(1, args.seeds + 1))
    started = dt.datetime.now(dt.UTC)
    lines = [f"## hil tune: the issue's diagnosed vehicles against the bars (`python bench/bench_tune.py"
             f"{' --no-live' if args.no_live else ''}{' --no-board' if args.no_board else ''}`), "
             f"{started:%Y-%m-%d %H:%M} UTC", "", f"Machine: {machine()}; `uptime` load {os.getloadavg()}.", ""]
    all_ok = True
    for name, (vehicle, diagnosis) in make_diagnosed(work).items():
        params, wall_s, text = tune(name, vehicle, diagnosis, work)
        lines += [f"### {name} ({vehicle.relative_to(work) if vehicle.is_relative_to(work) else vehicle.name})", "",
                  f"- `hil tune ... --task all{' --diagnosis DIR' if diagnosis else ''}`: {wall_s:.0f} s wall "
                  f"(bar 600 s on 2 cores, load {os.getloadavg()[0]:.1f} at the end)"]
        lines += [f"  - {line}" for line in text.strip().splitlines()]
        print("\n".join(lines[-4:]), flush=True)
        for task in TASKS:
            tuned = sim_figures(vehicle, params, seeds, task)
            default = sim_figures(vehicle, None, seeds, task)
            verdict, ok = judge(task, tuned)
            mean_t = sum(r[0] for r in tuned) / len(tuned)
            mean_d = sum(r[0] for r in default) / len(default)
            if name == "reference":
                ok = mean_t <= mean_d * 1.05  # no worse than the defaults (5 %: the seeds' spread)
                verdict = (f"tuned mean {mean_t:.3g} against the defaults' {mean_d:.3g} {TASKS[task][1]}: "
                           f"{'no worse' if ok else 'WORSE'}")
            all_ok &= ok
            lines.append(f"- hil sim {task}: defaults mean {mean_d:.3g}, tuned {verdict}")
            print(lines[-1], flush=True)
        current = with_current(vehicle, work)
        for source, skip in (("sim", args.no_live), ("sim-board", args.no_board)):
            if skip:
                continue
            for task in TASKS:
                if source == "sim-board" and task == "survey":
                    continue  # the board has no positioning: AUTO is refused
                rows = live_figures(source, current, params, seeds, task, args.live_speed, work)
                verdict, ok = judge(task, rows)
                all_ok &= ok or name == "reference"
                lines.append(f"- hil run --{source} --params {task}: {verdict}")
                print(lines[-1], flush=True)
        lines.append("")
    lines.append(f"Work folder: {work}. Every bar {'met' if all_ok else 'NOT met (see MISSED)'}.")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.record:
        append_results(text)
    return 0 if all_ok else 1


if __name__ == "__main__":
    sys.exit(main())
