"""Emulated-board benchmarks: the compiled firmware (firmware/build/rov.elf) on simboard.

    python bench/bench_board.py [--minutes 10] [--trials 300] [--results bench/RESULTS.md]

Everything runs the real image on the emulated ATmega2560 (simavr, paced to real time),
its UART on a pty read through rov_hil.link.VehicleLink as a USB port, the model in the loop
through the emulated sensors.

1. Telemetry at 115200 for --minutes: the vehicle armed and driven (relays switching),
   GCS heartbeats at 1 Hz; every planned message at its rate (ATTITUDE, SCALED_IMU and
   SERVO_OUTPUT_RAW 50 Hz, SCALED_PRESSURE2 10 Hz, VFR_HUD 5 Hz, HEARTBEAT and SYS_STATUS
   1 Hz, from the counts over the run), 0 frames lost (sequence gaps at the ground station,
   CRC errors, bytes the emulator could not deliver), drop_rate_comm 0.
2. MANUAL_CONTROL to relay pin: threshold relay mode, the vehicle armed at neutral; each
   trial writes one MANUAL_CONTROL that switches the main thrusters on (or off) and waits
   for the pin change on simboard's event channel; the latency is wall time from the write
   to the event's arrival (it includes the pty, the AVR's UART at 115200, the firmware's
   5 ms tick and the emulator's 1 ms slice). Trials are 0.45 s apart, inside the vehicle's
   relay switching budget (the firmware refuses a switch-on the budget cannot pay). Bar:
   p99 <= 30 ms.
3. The AVR's loop: the firmware's own figures (LOOP_MAX_US, LOOP_IDLE_PCT, STACK_FREE_B
   parameters over the last 10 s, and its periodic "Loop max ... idle ...%" STATUSTEXT)
   with the full telemetry plan and the attitude filter running. Bar: >= 30 % idle.
4. The emulator's ceiling: simboard --speed 0 (unpaced) for 20 emulated seconds with the
   firmware idle-disarmed, emulated seconds per wall second.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import time
from collections import Counter
from datetime import UTC, datetime
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from _results import RESULTS, append_results, machine

from rov_hil.link.pty_pair import collect
from rov_hil.simboard import board_link, ensure_built
from rov_hil.telemetry import MAV_RESULT_ACCEPTED, Attitude, StatusText, SysStatus

PLAN_HZ = {"ATTITUDE": 50.0, "SCALED_IMU": 50.0, "SERVO_OUTPUT_RAW": 50.0, "SCALED_PRESSURE2": 10.0,
           "VFR_HUD": 5.0, "HEARTBEAT": 1.0, "SYS_STATUS": 1.0}
LATENCY_BAR_S = 0.030
HOLD_S = 0.45  # between two trials: 2.2 operations a second per ENABLE relay, under its budget
IDLE_BAR_PCT = 30.0
LOOP_TEXT = re.compile(r"Loop max (\d+) us idle (\d+)% stack free (\d+) B")


def telemetry(minutes: float) -> dict:
    with board_link() as (board, link):
        assert link.arm().result == MAV_RESULT_ACCEPTED
        counts: Counter[str] = Counter()
        loop_texts = []
        drop_rates = []
        boot_ms = []  # ATTITUDE.time_boot_ms: the firmware's own clock
        t0 = time.monotonic()
        end = t0 + minutes * 60.0
        k = 0
        next_note = t0 + 60.0
        while time.monotonic() < end:
            k += 1
            # Forward, turn, dive and back in turns: relays switch, reversals happen.
            x, z, r = [(1000, 500, 0), (500, 300, 400), (0, 800, -1000), (-700, 500, 0)][(k // 40) % 4]
            for f in collect(link, 0.05, manual=(x, 0, z, r)):
                if f.src_system != 1:
                    continue
                counts[type(f.record).__name__] += 1
                if isinstance(f.record, StatusText):
                    m = LOOP_TEXT.search(f.record.text)
                    if m:
                        loop_texts.append(tuple(int(v) for v in m.groups()))
                if isinstance(f.record, SysStatus):
                    drop_rates.append(f.record.drop_rate_comm)
                if isinstance(f.record, Attitude):
                    boot_ms.append(f.record.time_boot_ms)
            if time.monotonic() >= next_note:
                next_note += 60.0
                print(f"  {(time.monotonic() - t0) / 60:.0f} min: lost {link.health().lost}", flush=True)
        wall = time.monotonic() - t0
        health = link.health()
        params = {n: link.param_get(n).value for n in ("LOOP_MAX_US", "LOOP_IDLE_PCT", "STACK_FREE_B")}
        stats = board.request_stats()
        names = {"Attitude": "ATTITUDE", "ScaledImu": "SCALED_IMU", "ServoOutputRaw": "SERVO_OUTPUT_RAW",
                 "ScaledPressure2": "SCALED_PRESSURE2", "VfrHud": "VFR_HUD", "Heartbeat": "HEARTBEAT",
                 "SysStatus": "SYS_STATUS"}
        vehicle_s = (boot_ms[-1] - boot_ms[0]) / 1000.0
        # Per second of the firmware's clock (its schedule), and per wall second (what the
        # emulator delivered in real time: the same when simboard keeps up).
        rates = {names[k]: v / vehicle_s for k, v in counts.items() if k in names}
        wall_rates = {names[k]: v / wall for k, v in counts.items() if k in names}
        return {
            "wall_s": wall,
            "vehicle_s": vehicle_s,
            "rates": rates,
            "wall_rates": wall_rates,
            "lost": health.lost,
            "received": health.received,
            "crc_errors": health.crc_errors,
            "bad_bytes": health.bad_bytes,
            "drop_rates": drop_rates,
            "tx_lost": stats.get("tx_lost", -1),
            "rx_lost": stats.get("rx_lost", -1),
            "speed": stats.get("run_speed", 0.0),
            "behind": stats.get("behind", 0),
            "loop_texts": loop_texts,
            "params": params,
        }


def latency(trials: int) -> list[float]:
    with board_link() as (board, link):
        assert link.param_set("RELAY_MODE", 1).value == 1.0
        assert link.arm().result == MAV_RESULT_ACCEPTED
        collect(link, 0.3, manual=(0, 0, 500, 0))
        out = []
        on = False
        for _ in range(trials):
            on = not on
            want = (1, 1, 0) if on else (0, 0, 0)
            n = len(board.pins)
            t_write = time.monotonic()
            link.manual_control(1000 if on else 0, 0, 500, 0)
            deadline = t_write + 0.5
            got = None
            while time.monotonic() < deadline and got is None:
                link.poll(0.001)
                for ev in board.pins[n:]:
                    if ev.levels == want:
                        got = ev
                        break
            if got is None:
                raise SystemExit(f"no pin change within 0.5 s of MANUAL_CONTROL (wanted {want})")
            out.append(got.wall_s - t_write)
            # Hold: past the dwell, and slow enough for the vehicle's switching budget (each relay
            # may switch 100 000 / 10 h = 166 times a minute; a faster toggle is refused by design).
            collect(link, HOLD_S, manual=(1000 if on else 0, 0, 500, 0))
        return out


def ceiling(elf: Path, simboard: Path, seconds: float = 20.0) -> float:
    out = subprocess.run(
        [str(simboard), "--speed", "0", "--duration", str(seconds), str(elf)],
        capture_output=True,
        text=True,
        timeout=600,
        stdin=subprocess.DEVNULL,
    )
    line = [ln for ln in out.stdout.splitlines() if ln.startswith("stats ")][-1]
    return float(dict(p.split("=") for p in line.split()[1:])["speed"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0, help="length of the telemetry run (default 10)")
    ap.add_argument("--trials", type=int, default=300, help="MANUAL_CONTROL-to-pin trials (default 300)")
    ap.add_argument("--results", type=Path, default=RESULTS, help="append the section here")
    ap.add_argument("--no-results", action="store_true", help="print only")
    args = ap.parse_args(argv)
    images = ensure_built()
    load0 = os.getloadavg()
    print("ceiling (unpaced, 20 emulated s) ...", flush=True)
    speed_max = ceiling(images.elf, images.simboard)
    print(f"  {speed_max:.2f}x real time")
    print(f"MANUAL_CONTROL to pin, {args.trials} trials ...", flush=True)
    lat = sorted(latency(args.trials))
    p50, p99 = statistics.median(lat), lat[min(len(lat) - 1, int(round(0.99 * len(lat))) - 1)]
    print(f"  p50 {p50 * 1e3:.1f} ms, p99 {p99 * 1e3:.1f} ms, max {lat[-1] * 1e3:.1f} ms")
    print(f"telemetry for {args.minutes:g} min ...", flush=True)
    tel = telemetry(args.minutes)
    load1 = os.getloadavg()
    rates = tel["rates"]
    rate_ok = all(rates.get(n, 0.0) >= 0.97 * hz for n, hz in PLAN_HZ.items())
    lost_total = tel["lost"] + tel["crc_errors"] + int(tel["tx_lost"]) + int(tel["rx_lost"])
    idle = tel["params"]["LOOP_IDLE_PCT"]
    worst_loop = max([tel["params"]["LOOP_MAX_US"]] + [t[0] for t in tel["loop_texts"]])
    min_idle = min([idle] + [t[1] for t in tel["loop_texts"]])
    lines = [f"{n} {rates.get(n, 0.0):.2f} Hz (plan {hz:g})" for n, hz in PLAN_HZ.items()]
    print(
        f"  vehicle clock {tel['vehicle_s']:.1f} s in {tel['wall_s']:.1f} s wall "
        f"(simboard: {tel['speed']:.4f}x over its run, fell behind {tel['behind']:.0f} times)"
    )
    print("  " + "; ".join(lines))
    print(
        f"  lost {tel['lost']} of {tel['received']} frames, CRC errors {tel['crc_errors']}, "
        f"emulator tx_lost {tel['tx_lost']:.0f} rx_lost {tel['rx_lost']:.0f}, drop_rate_comm max "
        f"{max(tel['drop_rates'] or [0])}"
    )
    print(
        f"  loop: max {worst_loop:.0f} us, idle {min_idle:.0f} % (worst of {len(tel['loop_texts'])} reports), "
        f"stack free {tel['params']['STACK_FREE_B']:.0f} B"
    )
    verdict = {
        "rates": rate_ok,
        "lost": lost_total == 0 and max(tel["drop_rates"] or [0]) == 0,
        "latency": p99 <= LATENCY_BAR_S,
        "idle": min_idle >= IDLE_BAR_PCT,
    }
    print("verdict:", ", ".join(f"{k} {'pass' if v else 'MISS'}" for k, v in verdict.items()))
    if not args.no_results:
        stamp = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
        shared = (
            f"load average {load0[0]:.1f} at the start, {load1[0]:.1f} at the end on "
            f"{os.cpu_count()} cores: the machine was shared with other work"
            if max(load0[0], load1[0]) > 0.5
            else "the machine was otherwise idle"
        )
        append_results(
            f"\n## Emulated board ({stamp})\n\n"
            f"Machine: {machine()}; {shared}. Command: `python bench/bench_board.py --minutes {args.minutes:g} "
            f"--trials {args.trials}`. The compiled firmware image on simboard (simavr ATmega2560 at 16 MHz, paced "
            f"to real time: {tel['vehicle_s']:.1f} s of the firmware's clock in {tel['wall_s']:.1f} s wall, simboard "
            f"{tel['speed']:.4f}x over its run, behind the wall clock {tel['behind']:.0f} times), model in the loop "
            f"through the emulated MPU-9250/AK8963/MS5837. Rates per second of the firmware's clock (per wall "
            f"second in brackets).\n\n"
            f"| figure | value | bar | |\n|---|---|---|---|\n"
            + "".join(
                f"| {n} rate | {rates.get(n, 0.0):.2f} Hz ({tel['wall_rates'].get(n, 0.0):.2f}) | {hz:g} Hz | "
                f"{'pass' if rates.get(n, 0) >= 0.97 * hz else 'MISS'} |\n"
                for n, hz in PLAN_HZ.items()
            )
            + f"| frames lost over {tel['wall_s'] / 60:.1f} min (seq gaps + CRC + emulator tx/rx) | {lost_total} of "
            f"{tel['received']} | 0 | {'pass' if verdict['lost'] else 'MISS'} |\n"
            f"| drop_rate_comm (max) | {max(tel['drop_rates'] or [0])} | 0 | |\n"
            f"| MANUAL_CONTROL to relay pin p50 / p99 / max ({len(lat)} trials) | {p50 * 1e3:.1f} / {p99 * 1e3:.1f} / "
            f"{lat[-1] * 1e3:.1f} ms | p99 <= 30 ms | {'pass' if verdict['latency'] else 'MISS'} |\n"
            f"| AVR loop worst case (firmware's LOOP_MAX_US and its reports) | {worst_loop:.0f} us | | |\n"
            f"| AVR idle share (worst 10 s window) | {min_idle:.0f} % | >= 30 % | "
            f"{'pass' if verdict['idle'] else 'MISS'} |\n"
            f"| stack never touched (STACK_FREE_B) | {tel['params']['STACK_FREE_B']:.0f} B | | |\n"
            f"| emulator unpaced (disarmed, idle link) | {speed_max:.2f}x real time | | |\n\n"
            "The loop figures are the firmware's own (Timer1 ticks of its main loop); simavr's TWI takes 9 us a byte "
            "(~1 MHz) where the real bus at 400 kHz takes 22.5 us, so bus time on the real board is longer than here.\n",
            args.results,
        )
    return 0 if all(verdict.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
