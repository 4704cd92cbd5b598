"""Soak: an hour of simulated flight at 20x with the console and the recording running.

    python bench/bench_soak.py [--vehicle-hours 1] [--speed 20] [--quick] [--no-results]

The emulated firmware (`python -m rov_hil.firmware_sim`, a separate process on a pty pair at
115200 baud) flies --vehicle-hours of vehicle time at --speed; the ground station is this
process: the real console app (rov_hil.console.app.build_app, as `hil run` builds it) run
headless under Textual's App.run_test, so it really renders at its 12 Hz, over a
VehicleLink writing the two-way .tlog, with the Rerun recorder writing the .rrd beside it
(rov_hil.recording.recorder_for_run, as `hil run` does). The pilot arms and flies a
one-minute pattern (forward, yaw, dive, climb, yaw back, hover) over and over, with
auto-repeating key presses through the console's own key handling.

Sampled every --sample-s wall seconds: resident memory of both processes (VmRSS from
/proc), the queues (the link's backlog, the console's outbox, the recorder's queue as deep
as it was when last emptied, i.e. its frames per fold; the firmware's UART queues and its
receive queue), telemetry counters (frames received, sequence-number loss, bad bytes; the
firmware's skipped telemetry and bytes the pty would not take), the console's redraws.
Bars: memory growth after warm-up <= 10 MB in each process, no queue that grows, no
telemetry dropped that the line could carry (the plan is 49 % of the line, so: none
skipped, none lost).

--quick: 2 minutes of vehicle time (a smoke run of the whole set-up, no verdict on memory).
Appends a section to bench/RESULTS.md unless --no-results.
"""

from __future__ import annotations

import argparse
import asyncio
import datetime
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from _results import append_results, machine  # noqa: E402  (bench/ is the script's folder)

from rov_hil.firmware_sim.runner import rss_kb  # noqa: E402

os.environ.setdefault("RERUN_ANALYTICS", "0")

PATTERN = (  # (vehicle seconds, key); None: hands off (neutral MANUAL_CONTROL still flows)
    (20.0, "w"), (10.0, "d"), (5.0, "f"), (5.0, "r"), (10.0, "a"), (10.0, None),
)
GROWTH_BAR_KB = 10 * 1024
QUEUE_NAMES = {"link_backlog": "link backlog", "outbox": "console outbox", "recorder_fold": "recorder frames per fold",
"state_messages": "message log", "fw_urgent_queue": "firmware urgent",
               "fw_normal_queue_bytes": "firmware normal [B]", "fw_rx_queue": "firmware rx"}


def key_at(vehicle_s: float) -> str | None:
    t = vehicle_s % sum(d for d, _ in PATTERN)
    for d, key in PATTERN:
        if t < d:
            return key
        t -= d
    return None


async def soak(args, tmp: Path) -> dict:
    from rov_hil.cli.headless import settle_heap
    from rov_hil.console.app import build_app
    from rov_hil.link.pty_pair import SimVehicle
    from rov_hil.link.vehicle_link import VehicleLink
    from rov_hil.model import load_vehicle
    from rov_hil.recording import recorder_for_run
    from rov_hil.telemetry import Attitude, Heartbeat, StatusText

    speed = args.speed
    vehicle = load_vehicle()
    fw_json = tmp / "firmware.json"
    tlog = tmp / "soak.tlog"
    # Start in real time and speed up once the console is reading: the seconds of start-up
    # (Rerun, Textual) would otherwise be minutes of vehicle time with nobody on the line.
    sim = SimVehicle(speed=1.0, stats_json=fw_json, extra_args=("--stats-every", "1"))
    sim.start()
    link = VehicleLink.open(sim.path, sim.baud, tlog=tlog, heartbeat_period_s=1.0)
    link.wait_heartbeat(10.0)
    settle_heap()  # as `hil run` does before it starts the console
    rec = None if args.no_recorder else recorder_for_run(tlog, vehicle=vehicle)
    # MANUAL_CONTROL at 5 per vehicle second: the pilot-input failsafe (3 vehicle s) sees a
    # steady stream at any --speed, as it does at 20 Hz in real time.
    app = build_app(link, recorder=rec, vehicle=vehicle, control_hz=5.0 * speed)
    pump = app.pump
    samples: list[dict] = []
    rearms = [-1]  # the first arming is not a re-arm
    load_start = os.getloadavg()
    vehicle_target = args.vehicle_hours * 3600.0

    def fw_stats() -> dict:
        try:
            return json.loads(fw_json.read_text())
        except (OSError, ValueError):
            return {}

    def sample(t0: float) -> dict:
        snap = app.state.snapshot()
        h = link.health()
        fw = fw_stats()
        s = {
            "wall_s": time.monotonic() - t0, "vehicle_s": snap.t_vehicle_s or 0.0,
            "ui_ticks": app.ticks,
            "gcs_rss_kb": rss_kb(), "fw_rss_kb": rss_kb(sim.pid),
            "link_backlog": len(link._backlog), "outbox": pump._outbox.qsize(),
            "recorder_fold": rec.last_fold_frames if rec else 0,
            "state_messages": len(snap.messages),
            "received": h.received, "lost": h.lost, "bad": h.bad_bytes + h.crc_errors,
            "redraws": app.redraws, "frames_in": pump.frames_in, "controls": pump.controls_sent,
            "armed": snap.armed, "tlog_records": link.tlog.records,
            "fw_urgent_queue": fw.get("urgent_queue", 0), "fw_normal_queue_bytes": fw.get("normal_queue_bytes", 0),
            "fw_rx_queue": fw.get("rx_queue", 0), "fw_tx_skipped": fw.get("tx_skipped", 0),
            "fw_tx_lost_bytes": fw.get("tx_lost_bytes", 0), "fw_speed": fw.get("achieved_speed", 0.0),
            "fw_vehicle_s": fw.get("vehicle_s", 0.0), "fw_max_urgent": fw.get("max_urgent_queue", 0),
            "fw_max_normal_bytes": fw.get("max_normal_queue_bytes", 0), "fw_faults": fw.get("model_faults", 0),
        }
        samples.append(s)
        return s

    async with app.run_test(headless=True, size=(120, 36)) as pilot:
        while pump.frames_in < 100:
            await pilot.pause(0.05)
        link.heartbeat_period_s = 1.0 / speed
        echo = await asyncio.to_thread(link.param_set, "SIM_SPEED", speed)
        assert echo.value == speed, echo
        t0 = time.monotonic()
        next_sample = t0
        next_key = t0
        last_print = t0
        vt0 = app.state.snapshot().t_vehicle_s or 0.0
        rearm_at = t0 + 1.0
        while True:
            now = time.monotonic()
            snap = app.state.snapshot()
            vt = (snap.t_vehicle_s or 0.0) - vt0
            if vt >= vehicle_target:
                break
            if not snap.armed and now >= rearm_at:  # after a failsafe, the pilot arms again
                rearm_at = now + 1.0
                rearms[0] += 1
                await pilot.press("A")
                await pilot.press("y")
            if now - t0 > vehicle_target / speed * 3 + 60:
                raise RuntimeError(f"the soak is far behind: {vt:.0f} vehicle s after {now - t0:.0f} wall s")
            if now >= next_sample:
                s = sample(t0)
                next_sample += args.sample_s
                if now - last_print >= 15.0:
                    last_print = now
                    print(f"  {s['wall_s']:6.1f} s wall, {vt:7.1f} vehicle s: gcs {s['gcs_rss_kb'] / 1024:.1f} MB, "
                          f"firmware {s['fw_rss_kb'] / 1024:.1f} MB, lost {s['lost']}, skipped {s['fw_tx_skipped']}, "
                          f"armed {s['armed']}", flush=True)
            if now >= next_key:
                key = key_at(vt)
                if key is not None:
                    await pilot.press(key)  # a held key's auto-repeat
                next_key = now + 0.04
            await pilot.pause(0.01)
        sample(t0)
        wall = time.monotonic() - t0
    app.stop_event.set()
    time.sleep(0.3)
    c0 = time.process_time()
    if rec is not None:
        rec.close()
    close_s = time.process_time() - c0
    folds = (rec.folds, rec.fold_s_max, list(rec.errors)) if rec is not None else (0, 0.0, [])
    link.close()
    sim.stop()
    fw_final = fw_stats()
    # What the log says about the flight: arming, failsafes, the vehicle's own loss view.
    from rov_hil.link.tlog import TlogReading, read_tlog

    damage = TlogReading()
    texts, disarm_events, att = [], 0, 0
    last_armed = None
    last_manual, manual_gaps = None, []
    for e in read_tlog(tlog, damage):
        r, src = e.frame.record, e.frame.src_system
        if src == 255 and type(r).__name__ == "ManualControl":
            t = e.t_wall_usec / 1e6
            if last_manual is not None:
                manual_gaps.append(t - last_manual)
            last_manual = t
        if src != 1:
            continue
        if isinstance(r, Attitude):
            att += 1
        elif isinstance(r, StatusText):
            texts.append(r.text)
        elif isinstance(r, Heartbeat):
            if last_armed and not r.armed:
                disarm_events += 1
            last_armed = r.armed
    return {"samples": samples, "wall_s": wall, "close_cpu_s": close_s, "fw": fw_final, "tlog_damage": damage.summary(),
            "failsafe_texts": [t for t in texts if "failsafe:" in t.lower()], "disarms": disarm_events,
            "attitude_frames": att, "tlog_bytes": tlog.stat().st_size, "rearms": rearms[0],
            "load_start": load_start, "load_end": os.getloadavg(), "recorder_folds": folds,
            "manual_gaps": sorted(manual_gaps)[-5:], "manual_gaps_over_150ms": sum(g > 0.15 for g in manual_gaps),
            "manual_gaps_over_100ms": sum(g > 0.10 for g in manual_gaps),
            "rrd_bytes": tlog.with_suffix(".rrd").stat().st_size if tlog.with_suffix(".rrd").exists() else 0}


def analyse(res: dict, args) -> dict:
    s = res["samples"]
    n = len(s)
    warm = next((i for i, x in enumerate(s) if x["wall_s"] >= max(20.0, 0.15 * res["wall_s"])), n // 4)
    after = s[warm:]

    def growth(key):
        vals = [x[key] for x in after]
        return vals[-1] - vals[0], max(vals) - min(vals), vals[0], vals[-1]

    def thirds(key):  # max before the last third, max in the last third
        third = max(1, len(after) // 3)
        return max(x[key] for x in after[:-third] or after), max(x[key] for x in after[-third:])

    out = {"warmup_wall_s": s[warm]["wall_s"], "samples": n}
    for key in ("gcs_rss_kb", "fw_rss_kb"):
        g, spread, first, last = growth(key)
        out[key] = {"first": first, "last": last, "growth": g, "spread": spread}
    queues = {}
    for key in ("link_backlog", "outbox", "recorder_fold", "state_messages", "fw_urgent_queue",
                "fw_normal_queue_bytes", "fw_rx_queue"):
        early, late = thirds(key)
        queues[key] = {"max": max(x[key] for x in s), "early_max": early, "late_max": late}
    out["queues"] = queues
    first, last, w = s[0], s[-1], s[warm]
    vehicle_s = last["vehicle_s"] - first["vehicle_s"]
    out["vehicle_s"] = vehicle_s
    out["received"], out["lost"], out["bad"] = last["received"], last["lost"], last["bad"]
    out["lost_after_warmup"] = last["lost"] - w["lost"]
    out["fw_tx_skipped"] = res["fw"].get("tx_skipped", last["fw_tx_skipped"])
    out["fw_tx_lost_bytes"] = res["fw"].get("tx_lost_bytes", last["fw_tx_lost_bytes"])
    out["fw_skipped_after_warmup"] = last["fw_tx_skipped"] - w["fw_tx_skipped"]
    out["fw_lost_bytes_after_warmup"] = last["fw_tx_lost_bytes"] - w["fw_tx_lost_bytes"]
    span_wall = (last["fw_vehicle_s"] - first["fw_vehicle_s"]) / max(1e-9, last["wall_s"] - first["wall_s"])
    out["fw_speed"] = span_wall  # vehicle seconds per wall second over the soak
    out["redraw_hz"] = (last["redraws"] - first["redraws"]) / max(1e-9, last["wall_s"] - first["wall_s"])
    out["attitude_per_vehicle_s"] = res["attitude_frames"] / max(1e-9, last["vehicle_s"])
    out["controls_per_vehicle_s"] = (last["controls"] - first["controls"]) / vehicle_s if vehicle_s else 0.0
    out["frames_per_wall_s"] = (last["frames_in"] - first["frames_in"]) / max(1e-9, last["wall_s"] - first["wall_s"])
    slope = []
    for key in ("gcs_rss_kb", "fw_rss_kb"):
        xs = [x["wall_s"] for x in after]
        ys = [x[key] for x in after]
        if len(xs) > 2:
            mx, my = statistics.fmean(xs), statistics.fmean(ys)
            b = sum((a - mx) * (c - my) for a, c in zip(xs, ys)) / max(1e-9, sum((a - mx) ** 2 for a in xs))
            slope.append(b * 3600 / 1024 * args.speed / args.speed)  # MB per wall hour
        else:
            slope.append(0.0)
    out["gcs_slope_mb_per_wall_h"], out["fw_slope_mb_per_wall_h"] = slope
    out["memory_ok"] = all(out[k]["growth"] <= GROWTH_BAR_KB and out[k]["spread"] <= GROWTH_BAR_KB * 1.5
                           for k in ("gcs_rss_kb", "fw_rss_kb"))
    # A queue grows when the last third of the run needs more room than all before it did.
    out["queues_ok"] = all(q["late_max"] <= 1.25 * q["early_max"] + 64 for q in queues.values())
    out["telemetry_ok"] = out["lost"] == 0 and out["fw_tx_skipped"] == 0 and out["fw_tx_lost_bytes"] == 0
    return out


def report(res: dict, a: dict, args) -> str:
    today = datetime.date.today().isoformat()
    hours = a["vehicle_s"] / 3600
    verdict = (lambda ok: "pass" if ok else "MISS") if not args.quick else (lambda ok: "(quick run)")
    q = a["queues"]
    mb = lambda kb: kb / 1024  # noqa: E731
    g, f = a["gcs_rss_kb"], a["fw_rss_kb"]
    lines = [
        f"\n## Soak: {hours:.2f} h of simulated flight at {args.speed:g}x, console "
        f"{'without the recording' if args.no_recorder else 'and recording'} running "
        f"(`python bench/bench_soak.py{' --quick' if args.quick else ''}{' --no-recorder' if args.no_recorder else ''}`), "
        f"{today}",
        f"Machine: {machine()}. Emulated firmware over a pty at 115200 baud; the console built as `hil run` "
        f"builds it, rendering headless (App.run_test, 120x36) at its 12 Hz; .tlog"
        f"{'' if args.no_recorder else ' and .rrd'} written; the pilot "
        f"armed and flew a one-minute pattern (forward, yaw, dive, climb, yaw back, hover) throughout. "
        f"{res['wall_s']:.0f} s wall, sampled every {args.sample_s:g} s; warm-up {a['warmup_wall_s']:.0f} s wall.",
        "",
        "| figure | result | bar | verdict |",
        "|---|---|---|---|",
        f"| ground station RSS after warm-up -> end | {mb(g['first']):.1f} -> {mb(g['last']):.1f} MB "
        f"({mb(g['growth']):+.1f} MB; spread {mb(g['spread']):.1f} MB; trend {a['gcs_slope_mb_per_wall_h']:+.1f} MB/h) | "
        f"<= 10 MB growth | {verdict(g['growth'] <= GROWTH_BAR_KB)} |",
        "| ground station RSS over the run, every ~20 s wall [MB] | "
        + " ".join(f"{x['gcs_rss_kb'] / 1024:.0f}" for x in res["samples"][:: max(1, round(20 / args.sample_s))])
        + " | | |",
        f"| firmware RSS after warm-up -> end | {mb(f['first']):.1f} -> {mb(f['last']):.1f} MB "
        f"({mb(f['growth']):+.1f} MB; spread {mb(f['spread']):.1f} MB) | <= 10 MB growth | "
        f"{verdict(f['growth'] <= GROWTH_BAR_KB)} |",
        "| queues, max before the last third vs in it: "
        + "; ".join(f"{QUEUE_NAMES[k]} {v['early_max']} vs {v['late_max']}" for k, v in q.items())
        + f" (firmware in-run peaks: {res['fw'].get('max_urgent_queue', '?')} urgent, "
        f"{res['fw'].get('max_normal_queue_bytes', '?')} B normal, {res['fw'].get('max_spill_bytes', '?')} B held for "
        f"the reader) | none grows | {verdict(a['queues_ok'])} |",
        f"| telemetry: frames received, lost (sequence gaps), bad | {a['received']:,}, {a['lost']}, {a['bad']} | "
        f"0 lost | {verdict(a['lost'] == 0)} |",
        f"| firmware: telemetry skipped (line full), bytes the pty would not take | {a['fw_tx_skipped']}, "
        f"{a['fw_tx_lost_bytes']} | 0, 0 | {verdict(a['fw_tx_skipped'] == 0 and a['fw_tx_lost_bytes'] == 0)} |",
        f"| ATTITUDE in the .tlog per vehicle second | {a['attitude_per_vehicle_s']:.2f} | 50 | |",
        f"| firmware achieved speed over the soak | {a['fw_speed']:.2f}x | {args.speed:g}x | |",
        f"| frames read by the console's link loop | {a['frames_per_wall_s']:,.0f} /s wall | | |",
        f"| console redraws | {a['redraw_hz']:.1f} Hz | >= 10 Hz | {verdict(a['redraw_hz'] >= 10)} |",
        f"| MANUAL_CONTROL per vehicle second | {a['controls_per_vehicle_s']:.1f} | | |",
        f"| failsafes during the flight (each followed by the pilot arming again) | {len(res['failsafe_texts'])} "
        f"({', '.join(sorted({t.split(':')[0] for t in res['failsafe_texts']})) or 'none'}) | | |",
        f"| ground-station stalls: MANUAL_CONTROL gaps > 100 ms / > 150 ms wall (longest) | "
        f"{res['manual_gaps_over_100ms']} / {res['manual_gaps_over_150ms']} "
        f"({max(res['manual_gaps'] or [0]) * 1000:.0f} ms) | 150 ms wall = the 3 s pilot failsafe at {args.speed:g}x | |",
        f"| recorder: folds on its own thread, longest fold + send, errors | {res['recorder_folds'][0]}, "
        f"{res['recorder_folds'][1] * 1000:.0f} ms, {len(res['recorder_folds'][2])} | off the link thread | |",
        f"| machine load average at start / end (other work on this shared machine) | "
        f"{res['load_start'][0]:.1f} / {res['load_end'][0]:.1f} | | |",
        f"| .tlog / .rrd written | {res['tlog_bytes'] / 1e6:.0f} MB / {res['rrd_bytes'] / 1e6:.0f} MB "
        f"({res['tlog_damage']}; .rrd close {res['close_cpu_s']:.1f} s CPU) | | |",
    ]
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--vehicle-hours", type=float, default=1.0)
    ap.add_argument("--speed", type=float, default=20.0)
    ap.add_argument("--sample-s", type=float, default=2.0)
    ap.add_argument("--quick", action="store_true", help="2 minutes of vehicle time")
    ap.add_argument(
        "--no-recorder",
        action="store_true",
        help="the same without the Rerun recording (to tell its share of memory and stalls)",
    )
    ap.add_argument("--keep", type=Path, default=None, help="keep the .tlog/.rrd in this folder")
    ap.add_argument("--no-results", action="store_true", help="print only, do not append to bench/RESULTS.md")
    args = ap.parse_args()
    if args.quick:
        args.vehicle_hours = 120.0 / 3600
    with tempfile.TemporaryDirectory(prefix="soak-") as tmpdir:
        tmp = args.keep or Path(tmpdir)
        tmp.mkdir(parents=True, exist_ok=True)
        res = asyncio.run(soak(args, tmp))
        (tmp / "samples.json").write_text(json.dumps(res["samples"]))
    a = analyse(res, args)
    print(json.dumps(dict(a.items()), indent=1))
    print("failsafe texts:", res["failsafe_texts"][:10])
    text = report(res, a, args)
    print(text)
    if not args.no_results:
        append_results(text, key="bench_soak_no_recorder" if args.no_recorder else "bench_soak")
    return 0


if __name__ == "__main__":
    sys.exit(main())
