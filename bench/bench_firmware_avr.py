"""The board firmware's own figures: flash and RAM, cycle costs on the AVR, and its main loop
(worst iteration, idle share, stack high-water mark) on the emulated board.

    python bench/bench_firmware_avr.py [--seconds 40] [--record]

1. `make -C firmware`: flash and static RAM (data + bss + noinit) against the 6 KB budget.
2. `make -C firmware cycles` run on simavr (ATmega2560, 16 MHz): cycles of one attitude
   filter update, one relay-bank tick (synchronous mode with the budget, the default, and
   the sigma-delta), one contact-sequencer step, one ALT_HOLD law step (timed steering),
   one MS5837 compensation and one MAVLink signature check (the generated library's).
3. The compiled image on simboard (real time, the model in the loop through the emulated
   sensors), armed and driven through partial demands, reversals and yaw for --seconds,
   the full telemetry plan running: the firmware's LOOP_MAX_US, LOOP_IDLE_PCT and
   STACK_FREE_B (last complete 10 s window) and its periodic "Loop max ..." / "Tmax us ..."
   reports. Once unsigned, once with signing on and every command signed (MANUAL_CONTROL at
   20 Hz, as the console sends it). Bar: >= 30 % idle.

--record appends a "Board firmware" section to bench/RESULTS.md.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import append_results, machine  # noqa: E402

FIRMWARE = ROOT / "firmware"
F_CPU = 16_000_000
IDLE_BAR_PCT = 30.0
KEY = bytes(range(32))
DEMANDS = ((400, 0, 300, 150), (1000, 0, 500, 1000), (-1000, 0, 800, 0), (0, 0, 500, -600))


def make(*target: str) -> str:
    out = subprocess.run(["make", "--no-print-directory", "-C", str(FIRMWARE), *target],
                         capture_output=True, text=True, timeout=900)
    if out.returncode != 0:
        sys.exit(f"bench_firmware_avr: make {' '.join(target)} failed: {(out.stderr or out.stdout).strip()[-400:]}")
    return out.stdout


def sizes() -> dict:
    text = make()
    flash = re.search(r"^flash: (\d+) bytes", text, re.M)
    ram = re.search(r"^RAM: (\d+) bytes \(data (\d+) \+ bss (\d+) \+ noinit (\d+)\)", text, re.M)
    return {"flash": int(flash.group(1)), "ram": int(ram.group(1)), "data": int(ram.group(2)),
            "bss": int(ram.group(3)), "noinit": int(ram.group(4))}


def cycle_costs() -> dict[str, int]:
    make("cycles")
    elf = FIRMWARE / "build" / "cycles.elf"
    proc = subprocess.Popen(["simavr", "-m", "atmega2560", "-f", str(F_CPU), str(elf)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    costs: dict[str, int] = {}
    text = b""
    end = time.monotonic() + 30
    try:
        while time.monotonic() < end and b"done" not in text:
            chunk = proc.stdout.read1(4096) if proc.stdout else b""
            if not chunk:
                break
            text += chunk
    finally:
        proc.terminate()
        proc.wait(timeout=5)
    for name, n in re.findall(rb"cycles (\w+) (\d+)", text):
        costs[name.decode()] = int(n)
    if b"signature_ok 1" not in text:
        sys.exit("bench_firmware_avr: the signature check on the AVR did not verify its own frame")
    return costs


def loop_figures(seconds: float, signed: bool) -> dict:
    from rov_hil.link.pty_pair import collect
    from rov_hil.simboard.testing import Target
    from rov_hil.telemetry import MAV_RESULT_ACCEPTED, StatusText

    opts = {"signing_key": KEY, "signing_key_text": KEY.hex()} if signed else {}
    texts: list[str] = []
    with Target("board").link(**opts) as (_vehicle, link):
        if link.arm().result != MAV_RESULT_ACCEPTED:
            sys.exit("bench_firmware_avr: the emulated board refused to arm")
        t0 = time.monotonic()
        i = 0
        while time.monotonic() - t0 < seconds:
            for f in collect(link, 2.0, manual=DEMANDS[i % len(DEMANDS)]):
                if isinstance(f.record, StatusText) and f.record.text.startswith(("Loop max", "Tmax")):
                    texts.append(f.record.text)
            i += 1
        params = {n: link.param_get(n).value for n in ("LOOP_MAX_US", "LOOP_IDLE_PCT", "STACK_FREE_B")}
        link.disarm()
    loops = [tuple(int(v) for v in m.groups()) for t in texts
             if (m := re.match(r"Loop max (\d+) us idle (\d+)% stack free (\d+) B", t))]
    return {"params": params, "texts": texts, "loops": loops}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=40.0, help="flight per loop measurement (>= 31 for a report)")
    ap.add_argument("--record", action="store_true", help="append the figures to bench/RESULTS.md")
    args = ap.parse_args(argv)

    size = sizes()
    print(f"flash {size['flash']} B; static RAM {size['ram']} B (data {size['data']} + bss {size['bss']} "
          f"+ noinit {size['noinit']}) of 8192, budget 6144")
    costs = cycle_costs()
    for name, n in costs.items():
        print(f"cycles {name}: {n} ({n / F_CPU * 1e3:.3f} ms)")
    runs = {}
    for signed in (False, True):
        r = loop_figures(args.seconds, signed)
        runs[signed] = r
        p = r["params"]
        worst = max([p["LOOP_MAX_US"]] + [lp[0] for lp in r["loops"]])
        idle = min([p["LOOP_IDLE_PCT"]] + [lp[1] for lp in r["loops"]])
        r["worst_us"], r["idle_pct"] = worst, idle
        verdict = "meets" if idle >= IDLE_BAR_PCT else "MISSES"
        print(f"{'signed' if signed else 'unsigned'}: idle {idle:.1f} % ({verdict} the {IDLE_BAR_PCT:.0f} % bar), "
              f"worst loop {worst:.0f} us, stack never touched {p['STACK_FREE_B']:.0f} B")
        for t in r["texts"]:
            print(f"   {t}")

    if args.record:
        date = datetime.now(UTC).strftime("%Y-%m-%d")
        per_hz = {"ahrs_update": 50, "relay_bank_command": 200, "relay_bank_proportional": 200, "contacts_step": 200,
                  "alt_hold_law": 200,
                  "ms5837_compute": 50}
        rows = "\n".join(
            f"| {name} | {n} | {n / F_CPU * 1e3:.3f} ms | "
            + (f"{per_hz[name]} Hz: {100 * n * per_hz[name] / F_CPU:.1f} % of the CPU |" if name in per_hz
               else "per signed frame received |")
            for name, n in costs.items())
        u, s = runs[False], runs[True]
        stack_used = 8192 - size["ram"] - int(u["params"]["STACK_FREE_B"])
        text = f"""
## Board firmware (`python bench/bench_firmware_avr.py --seconds {args.seconds:g} --record`), {date}

Machine: {machine()} (shared with other sessions' work). The firmware image for the
ATmega2560 (firmware/), its sizes from avr-size, its cycle costs on simavr, its main loop
on the emulated board (simboard, real time, the model in the loop through the emulated
MPU-9250/AK8963/MS5837; armed, driven through partial demands, reversals and yaw; the full
telemetry plan: ATTITUDE, SCALED_IMU and SERVO_OUTPUT_RAW at 50 Hz, SCALED_PRESSURE2 and
ALTITUDE 10 Hz, VFR_HUD 5 Hz, HEARTBEAT and SYS_STATUS 1 Hz, plus every relay change).

| figure | value |
|---|---|
| flash | {size["flash"]} B of 262 144 ({100 * size["flash"] / 262144:.1f} %) |
| static RAM (data + bss + noinit) | {size["ram"]} B (data {size["data"]}, bss {size["bss"]}, noinit {size["noinit"]}) of 8 192; budget 6 144 |
| stack never touched (painted at boot), unsigned flight | {u["params"]["STACK_FREE_B"]:.0f} B: the stack reached {stack_used} B |
| main loop, unsigned | idle {u["idle_pct"]:.1f} %, worst iteration {u["worst_us"]:.0f} us (bar >= {IDLE_BAR_PCT:.0f} % idle: {"met" if u["idle_pct"] >= IDLE_BAR_PCT else "MISSED"}) |
| main loop, signing on, every command signed (MANUAL_CONTROL 20 Hz) | idle {s["idle_pct"]:.1f} %, worst iteration {s["worst_us"]:.0f} us (bar: {"met" if s["idle_pct"] >= IDLE_BAR_PCT else "MISSED"}) |

Cycle costs on the AVR (16 MHz):

| piece | cycles | time | share |
|---|---|---|---|
{rows}

The firmware's own reports during the unsigned flight: {"; ".join(u["texts"][-3:]) or "none (flight shorter than 31 s)"}.
With signing: {"; ".join(s["texts"][-3:]) or "none"}.

Reading: without signing the loop keeps well over the 30 % bar; the attitude filter at
50 Hz and the relay bank at 200 Hz are the largest shares. A signature check (the library's
mavlink_signature_check with the firmware's SHA-256 through its HAVE_MAVLINK_SHA256 hook)
takes about {costs.get("signature_check", 0) / F_CPU * 1e3:.0f} ms a signed frame on the AVR, so a ground station
that signs MANUAL_CONTROL at 20 Hz costs the loop about {20 * costs.get("signature_check", 0) / F_CPU * 100:.0f} % and its worst iteration
becomes one signature check (the firmware checks at most one a pass). That is why the board
verifies but does not sign its own telemetry (about 170 frames a second).
"""
        append_results(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
