"""Benchmark of the pilot console and the Rerun recording, against the emulated firmware.

    python bench/bench_console.py [--seconds 20] [--record-seconds 15] [--repeats 3] [--no-results]

1. Console: the real app in a real terminal (a pty, 120x36, TERM=xterm-256color), over a
   VehicleLink to `python -m rov_hil.firmware_sim` streaming its 50 Hz telemetry; the pilot arms and
   holds "forward" (keys written into the terminal, auto-repeat at 30 Hz). Figures: panel
   redraws per second, terminal updates per second (distinct bursts of output the parent
   reads), CPU of the console process (UI + link worker, all threads) as % of one core.
   Bars: >= 10 Hz redraw, <= 30 % of one core.
2. Recording: the console's link loop (LinkPump, no UI) over the same firmware, alternating
   runs without and with the Recorder writing a .rrd. Figures: CPU of the process (all
   threads, rerun's own included) per second of flight, and the recorder's own share of the
   link thread. Bar: the recording adds <= 10 % to the link loop's CPU time.

Appends a section to bench/RESULTS.md (machine, date, figures, pass/miss).
"""

from __future__ import annotations

import argparse
import datetime
import fcntl
import json
import os
import pty
import resource
import select
import statistics
import struct
import subprocess
import sys
import tempfile
import termios
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from _results import append_results, machine  # noqa: E402  (bench/ is the script's folder)

COLS, ROWS = 120, 36


# -- 1. the console in a terminal ---------------------------------------------------------


def console_child(device: str, baud: int, seconds: float, stats_path: str) -> None:
    """Runs in the pty child: the console as `hil run` builds it, for `seconds`."""
    from rov_hil.console.app import build_app
    from rov_hil.link.vehicle_link import VehicleLink

    link = VehicleLink.open(device, baud)
    app = build_app(link)
    marks: dict[str, float] = {}

    def start_window() -> None:
        marks["t0"] = time.monotonic()
        marks["cpu0"] = _cpu_s()
        marks["r0"] = app.redraws
        marks["pump0"] = app.pump.cpu_s

    def finish() -> None:
        wall = time.monotonic() - marks["t0"]
        out = {
            "wall_s": wall,
            "cpu_s": _cpu_s() - marks["cpu0"],
            "redraws": app.redraws - marks["r0"],
            "pump_cpu_s": app.pump.cpu_s - marks["pump0"],
            "frames_in": app.pump.frames_in,
            "controls_sent": app.pump.controls_sent,
            "armed": app.state.snapshot().armed,
            "servo": app.state.snapshot().servo_us,
        }
        Path(stats_path).write_text(json.dumps(out))
        app.exit()

    app.call_later(lambda: app.set_timer(2.0, start_window))  # after start-up
    app.call_later(lambda: app.set_timer(2.0 + seconds, finish))
    app.run()
    app.stop_event.set()
    time.sleep(0.2)
    link.close()


def _cpu_s() -> float:
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


def bench_console(seconds: float) -> dict:
    from rov_hil.link.pty_pair import SimVehicle

    with SimVehicle(speed=1.0) as sim, tempfile.TemporaryDirectory() as tmp:
        stats_path = os.path.join(tmp, "console.json")
        pid, master = pty.fork()
        if pid == 0:  # child: the console
            os.environ["TERM"] = "xterm-256color"
            try:
                console_child(sim.path, sim.baud, seconds, stats_path)
            finally:
                os._exit(0)
        fcntl.ioctl(master, termios.TIOCSWINSZ, struct.pack("HHHH", ROWS, COLS, 0, 0))
        t_start = time.monotonic()
        bursts, nbytes, last_rx = 0, 0, 0.0
        burst_times: list[float] = []
        keys_sent = 0
        next_key = t_start + 1.5
        phase = "wait"
        while True:
            now = time.monotonic()
            r, _, _ = select.select([master], [], [], 0.005)
            if r:
                try:
                    data = os.read(master, 65536)
                except OSError:
                    break
                if not data:
                    break
                nbytes += len(data)
                if now - last_rx > 0.02:  # a new screen update
                    bursts += 1
                    burst_times.append(now)
                last_rx = now
            # the pilot: arm, confirm, then hold forward (30 Hz auto-repeat)
            if now >= next_key:
                if phase == "wait":
                    os.write(master, b"A")
                    phase, next_key = "confirm", now + 0.3
                elif phase == "confirm":
                    os.write(master, b"y")
                    phase, next_key = "fly", now + 0.5
                else:
                    os.write(master, b"w")
                    keys_sent += 1
                    next_key = now + 1 / 30
            if now - t_start > seconds + 20:
                break
            try:
                done, _ = os.waitpid(pid, os.WNOHANG)
            except ChildProcessError:
                break
            if done:
                break
        try:
            os.waitpid(pid, 0)
        except ChildProcessError:
            pass
        stats = json.loads(Path(stats_path).read_text())
    t0 = t_start + 2.0
    window = [t for t in burst_times if t0 <= t <= t0 + stats["wall_s"]]
    stats["terminal_updates_hz"] = len(window) / stats["wall_s"]
    stats["redraw_hz"] = stats["redraws"] / stats["wall_s"]
    stats["cpu_pct"] = 100.0 * stats["cpu_s"] / stats["wall_s"]
    stats["ui_cpu_pct"] = 100.0 * (stats["cpu_s"] - stats["pump_cpu_s"]) / stats["wall_s"]
    stats["link_cpu_pct"] = 100.0 * stats["pump_cpu_s"] / stats["wall_s"]
    stats["terminal_kib_s"] = nbytes / 1024 / (time.monotonic() - t_start)
    stats["keys_sent"] = keys_sent
    return stats


# -- 2. the recording's cost to the link loop ---------------------------------------------


def pump_run(device: str, baud: int, seconds: float, record: bool, tmp: str, k: int) -> dict:
    from rov_hil.console.piloting import PilotInput
    from rov_hil.console.pump import LinkPump
    from rov_hil.console.state import VehicleState
    from rov_hil.link.vehicle_link import VehicleLink
    from rov_hil.recording import open_recorder

    link = VehicleLink.open(device, baud, tlog=os.path.join(tmp, f"run{k}.tlog"))
    recorder = open_recorder(os.path.join(tmp, f"run{k}.rrd")) if record else None
    pump = LinkPump(link, VehicleState(), pilot=PilotInput(), recorder=recorder, heartbeat_hz=None)
    for _ in range(50):
        pump.step()
    pump.cpu_s = pump.recorder_cpu_s = 0.0
    pump.frames_in = 0
    fold0 = recorder.fold_cpu_s if recorder is not None else 0.0
    c0, t0 = time.process_time(), time.monotonic()
    while time.monotonic() - t0 < seconds:
        pump.step()
    cpu = time.process_time() - c0
    wall = time.monotonic() - t0
    # The recorder's cost: queueing in the link loop plus folding and sending on its own thread.
    fold_cpu = (recorder.fold_cpu_s - fold0) if recorder is not None else 0.0
    close_s = 0.0
    if recorder is not None:  # after the run: the last flush and closing the file, once
        r0 = time.process_time()
        recorder.close()
        close_s = time.process_time() - r0
    link.close()
    return {"record": record, "wall_s": wall, "process_cpu_s": cpu, "loop_cpu_s": pump.cpu_s,
            "recorder_cpu_s": pump.recorder_cpu_s + fold_cpu, "recorder_queue_cpu_s": pump.recorder_cpu_s,
            "frames": pump.frames_in, "close_cpu_s": close_s}


def bench_recording(seconds: float, repeats: int) -> dict:
    """Alternating runs in fresh processes, so one run's leftovers do not bill the next."""
    from rov_hil.link.pty_pair import SimVehicle

    runs = []
    with SimVehicle(speed=1.0) as sim, tempfile.TemporaryDirectory() as tmp:
        for k in range(2 * repeats):
            record = k % 2 == 1
            out = subprocess.run(
                [sys.executable, __file__, "--pump-child", sim.path, str(sim.baud), str(seconds),
                 "1" if record else "0", tmp, str(k)],
                capture_output=True, text=True, timeout=seconds + 60, cwd=str(ROOT))
            if out.returncode != 0:
                raise RuntimeError(out.stderr[-2000:])
            runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    base = [r for r in runs if not r["record"]]
    rec = [r for r in runs if r["record"]]

    def per_s(rs, key):
        return statistics.median(r[key] / r["wall_s"] for r in rs)

    out = {
        "runs": runs,
        "base_process_ms_s": 1000 * per_s(base, "process_cpu_s"),
        "rec_process_ms_s": 1000 * per_s(rec, "process_cpu_s"),
        "base_loop_ms_s": 1000 * per_s(base, "loop_cpu_s"),
        "rec_loop_ms_s": 1000 * per_s(rec, "loop_cpu_s"),
        "recorder_ms_s": 1000 * per_s(rec, "recorder_cpu_s"),
        "frames_per_s": per_s(base, "frames"),
        "close_ms": 1000 * statistics.median(r["close_cpu_s"] for r in rec),
    }
    out["recorder_share_pct"] = 100 * out["recorder_ms_s"] / out["base_loop_ms_s"]
    out["process_overhead_pct"] = 100 * (out["rec_process_ms_s"] - out["base_process_ms_s"]) / out["base_process_ms_s"]
    return out


# -- report -------------------------------------------------------------------------------


def report(c: dict | None, r: dict | None, args) -> str:
    today = datetime.date.today().isoformat()
    lines = [f"\n## Pilot console and Rerun recording (`python bench/bench_console.py`), {today}",
             f"Machine: {machine()}. Emulated firmware over a pty at 115200 baud, its 50 Hz plan "
             f"(ATTITUDE, SCALED_IMU, SERVO_OUTPUT_RAW at 50 Hz; ~177 messages/s).", "",
             "| figure | result | bar |", "|---|---|---|"]
    if c is not None:
        ok_rate = c["redraw_hz"] >= 10 and c["terminal_updates_hz"] >= 10
        ok_cpu = c["cpu_pct"] <= 30
        lines += [
            f"| console panel redraws ({args.seconds:.0f} s, armed, 'forward' held) | {c['redraw_hz']:.1f} Hz | "
            f">= 10 Hz: {'pass' if c['redraw_hz'] >= 10 else 'MISS'} |",
            f"| terminal updates reaching the pty | {c['terminal_updates_hz']:.1f} Hz "
            f"({c['terminal_kib_s']:.0f} KiB/s) | >= 10 Hz: {'pass' if ok_rate else 'MISS'} |",
            f"| console process CPU (UI + link worker) | {c['cpu_pct']:.1f} % of one core | "
            f"<= 30 %: {'pass' if ok_cpu else 'MISS'} |",
            f"| of which the link worker | {c['link_cpu_pct']:.1f} % | |",
            f"| MANUAL_CONTROL sent | {c['controls_sent']} in {c['wall_s'] + 2:.0f} s "
            f"({c['controls_sent'] / (c['wall_s'] + 2):.0f} Hz) | >= 10 Hz: "
            f"{'pass' if c['controls_sent'] / (c['wall_s'] + 2) >= 10 else 'MISS'} |",
        ]
    if r is not None:
        ok = r["recorder_share_pct"] <= 10
        lines += [
            f"| link loop CPU, no recording (median of {args.repeats}) | {r['base_loop_ms_s']:.1f} ms/s "
            f"(process {r['base_process_ms_s']:.1f} ms/s) | |",
            f"| link loop CPU, recording a .rrd | {r['rec_loop_ms_s']:.1f} ms/s "
            f"(process {r['rec_process_ms_s']:.1f} ms/s) | |",
            f"| the recorder's own CPU (queueing in the loop + folding on its thread) | {r['recorder_ms_s']:.2f} ms/s "
            f"= {r['recorder_share_pct']:.1f} % of the loop | <= 10 %: {'pass' if ok else 'MISS'} |",
            f"| whole-process CPU, recording vs not (all threads, rerun's included) | "
            f"{r['process_overhead_pct']:+.1f} % | <= 10 %: {'pass' if r['process_overhead_pct'] <= 10 else 'MISS'} |",
            f"| closing the .rrd at the end of a run (once) | {r['close_ms']:.0f} ms CPU | |",
        ]
    lines += ["", "How: the console pushes a state snapshot into its panels on a 12 Hz timer; each "
              "panel's reactive attributes are rounded to what it shows, so only changed panels "
              "repaint. The link loop runs in one worker thread. The recorder only queues frames "
              "in the loop; its own thread folds them into columns (send_columns) every 2 s."]
    return "\n".join(lines) + "\n"


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "--pump-child":
        device, baud, seconds, record, tmp, k = sys.argv[2:8]
        print(json.dumps(pump_run(device, int(baud), float(seconds), record == "1", tmp, int(k))))
        return 0
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--record-seconds", type=float, default=15.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--skip-console", action="store_true")
    ap.add_argument("--skip-recording", action="store_true")
    ap.add_argument("--no-results", action="store_true", help="print only, do not append to bench/RESULTS.md")
    args = ap.parse_args()
    c = None if args.skip_console else bench_console(args.seconds)
    if c is not None:
        print(json.dumps(dict(c.items()), indent=1))
    r = None if args.skip_recording else bench_recording(args.record_seconds, args.repeats)
    if r is not None:
        print(json.dumps({k: v for k, v in r.items() if k != "runs"}, indent=1))
    text = report(c, r, args)
    print(text)
    if not args.no_results:
        append_results(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
