"""Benchmark of flying with a gamepad: how soon a stick movement and an unplug reach the wire,
and what reading the pad costs.

    python bench/bench_gamepad.py [--moves 200] [--unplugs 30] [--seconds 10] [--no-results]

The pad is a recorded-stream device (rov_hil.console.gamepad.replay.PipeSource: the kernel's
struct input_event through a pipe) read by the real gamepad service; the console's link loop
(LinkPump, no UI) sends MANUAL_CONTROL at 20 Hz over a VehicleLink to `python -m rov_hil.firmware_sim`
on a pty. Figures:

1. stick -> wire: from writing a stick frame to the first MANUAL_CONTROL carrying it. The
   demand goes out on the steady 20 Hz tick, so this is up to one period (50 ms) by design;
   bar: p95 <= 55 ms.
2. unplug -> neutral on the wire: from the pad's end to the first neutral MANUAL_CONTROL (the
   link loop sends it at once, not at the next tick); bar: max <= 50 ms (one period).
3. the gamepad service's CPU while both sticks move at 250 events/s (a pad's report rate):
   process CPU minus the writer's own, per second of streaming; bar: <= 2 % of one core.

Appends a section to bench/RESULTS.md (machine, date, figures, pass/miss).
"""

from __future__ import annotations

import argparse
import datetime
import math
import random
import statistics
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
from _results import append_results, machine  # noqa: E402
from gamepad_streams import raw, xpad  # noqa: E402

from rov_hil.console.gamepad.codes import ABS_CODES as A  # noqa: E402
from rov_hil.console.gamepad.codes import EV_ABS  # noqa: E402
from rov_hil.console.gamepad.mapping import load_mapping  # noqa: E402
from rov_hil.console.gamepad.pilot import PadPilot  # noqa: E402
from rov_hil.console.gamepad.reader import AxisRange  # noqa: E402
from rov_hil.console.gamepad.replay import DeviceDirectory, PipeSource  # noqa: E402
from rov_hil.console.gamepad.service import Gamepad  # noqa: E402
from rov_hil.console.pump import CONTROL_HZ, LinkPump  # noqa: E402
from rov_hil.console.state import VehicleState  # noqa: E402
from rov_hil.link.pty_pair import SimVehicle  # noqa: E402
from rov_hil.link.vehicle_link import VehicleLink  # noqa: E402
from rov_hil.telemetry import ManualControl  # noqa: E402

PAD = "/dev/input/event-bench"
PERIOD_S = 1.0 / CONTROL_HZ
XPAD_STICK = AxisRange(-32768, 32767)


class Wire:
    """The link's send, timed."""

    def __init__(self, link) -> None:
        self.sent: list[tuple[float, ManualControl]] = []
        self._lock = threading.Lock()
        self._send = link.send
        link.send = self.send

    def send(self, record) -> None:
        if isinstance(record, ManualControl):
            with self._lock:
                self.sent.append((time.monotonic(), record))
        self._send(record)

    def first_after(self, t0: float, pred, timeout_s: float = 1.0) -> float | None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                for t, _mc in reversed(self.sent):
                    if t < t0:
                        break
                hit = [t for t, mc in self.sent if t >= t0 and pred(mc)]
            if hit:
                return hit[0] - t0
            time.sleep(0.001)
        return None


def pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, max(0, math.ceil(q * len(s)) - 1))]


def wait(cond, timeout_s: float = 3.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.002)
    return cond()


def wire_figures(moves: int, unplugs: int) -> dict:
    m = load_mapping()
    rng = random.Random(7)
    with SimVehicle(speed=1.0) as sim:
        link = VehicleLink.open(sim.path, sim.baud)
        wire = Wire(link)
        d = DeviceDirectory()
        src = d.plug(PipeSource.from_recording(xpad(), PAD))
        pad = Gamepad(PAD, m, lister=d.lister, opener=d.opener, rescan_s=0.05).start()
        pilot = PadPilot(pad, gain=1.0)
        pump = LinkPump(link, VehicleState(), pilot=pilot, heartbeat_hz=1.0)
        stop = threading.Event()
        th = threading.Thread(target=pump.run, args=(stop,), daemon=True)
        th.start()
        try:
            assert wait(lambda: pad.status().state == "connected")
            stick_ms = []
            for i in range(moves):
                frac = rng.uniform(0.3, 1.0) * (1 if i % 2 else -1)
                want = round(1000 * m.axes["forward"].shape(XPAD_STICK.normalise(raw(frac))))
                time.sleep(rng.uniform(0.0, 2 * PERIOD_S))  # at random phases of the 20 Hz tick
                t0 = time.monotonic()
                src.frame((EV_ABS, A["ABS_RY"], raw(frac)))
                dt = wire.first_after(t0, lambda mc, w=want: mc.x == w)
                if dt is not None:
                    stick_ms.append(1000 * dt)
            unplug_ms = []
            for _ in range(unplugs):
                src.frame((EV_ABS, A["ABS_RY"], raw(-1.0)))
                t1 = time.monotonic()
                wire.first_after(t1, lambda mc: mc.x == 1000)
                time.sleep(rng.uniform(0.0, 2 * PERIOD_S))
                t0 = time.monotonic()
                d.unplug(PAD)
                dt = wire.first_after(t0, lambda mc: mc.x == 0)
                if dt is not None:
                    unplug_ms.append(1000 * dt)
                src = d.plug(PipeSource.from_recording(xpad(), PAD))
                assert wait(lambda: pad.status().state == "connected")
        finally:
            stop.set()
            th.join(2.0)
            pad.stop()
            link.close()
    return {"stick_ms": stick_ms, "unplug_ms": unplug_ms, "moves": moves, "unplugs": unplugs}


def cpu_figures(seconds: float, rate_hz: float = 250.0) -> dict:
    """The service reading a pad whose sticks move all the time."""
    d = DeviceDirectory()
    src = d.plug(PipeSource.from_recording(xpad(), PAD))
    pad = Gamepad(PAD, load_mapping(), lister=d.lister, opener=d.opener).start()
    assert wait(lambda: pad.status().state == "connected")
    writer_cpu = [0.0]
    frames = [0]

    def write() -> None:
        c0 = time.thread_time()
        t0 = time.monotonic()
        n = 0
        while time.monotonic() - t0 < seconds:
            ph = 2 * math.pi * n / rate_hz
            src.frame((EV_ABS, A["ABS_RY"], raw(math.sin(ph))), (EV_ABS, A["ABS_X"], raw(math.cos(0.7 * ph))),
                      (EV_ABS, A["ABS_Y"], raw(0.5 * math.sin(1.3 * ph))))
            n += 1
            time.sleep(max(0.0, t0 + n / rate_hz - time.monotonic()))
        writer_cpu[0] = time.thread_time() - c0
        frames[0] = n

    idle0 = time.process_time()
    time.sleep(1.0)
    idle_cpu = time.process_time() - idle0  # the service waiting on a silent pad, 1 s
    p0, w0 = time.process_time(), time.monotonic()
    w = threading.Thread(target=write)
    w.start()
    w.join()
    wall = time.monotonic() - w0
    proc = time.process_time() - p0
    pad.stop()
    return {"service_pct": 100 * (proc - writer_cpu[0]) / wall, "idle_pct": 100 * idle_cpu,
            "frames": frames[0], "wall_s": wall}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--moves", type=int, default=200)
    ap.add_argument("--unplugs", type=int, default=30)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--no-results", action="store_true")
    args = ap.parse_args()
    w = wire_figures(args.moves, args.unplugs)
    c = cpu_figures(args.seconds)
    s, u = w["stick_ms"], w["unplug_ms"]
    rows = [
        ("stick -> wire, median / p95 / max", f"{statistics.median(s):.1f} / {pct(s, 0.95):.1f} / {max(s):.1f} ms "
         f"({len(s)} of {w['moves']} moves)", f"p95 <= 55 ms: {'pass' if pct(s, 0.95) <= 55 else 'MISS'}"),
        ("unplug -> neutral on the wire, median / max", f"{statistics.median(u):.1f} / {max(u):.1f} ms "
         f"({len(u)} of {w['unplugs']} unplugs)", f"max <= 50 ms: {'pass' if max(u) <= 50 else 'MISS'}"),
        ("gamepad service CPU, sticks moving at 250 events/s", f"{c['service_pct']:.2f} % of one core "
         f"({c['frames']} frames in {c['wall_s']:.1f} s)", f"<= 2 %: {'pass' if c['service_pct'] <= 2 else 'MISS'}"),
        ("gamepad service CPU, pad silent", f"{c['idle_pct']:.2f} % of one core", ""),
    ]
    table = "\n".join(f"| {a} | {b} | {c_} |" for a, b, c_ in rows)
    text = (f"\n## Gamepad: stick and unplug to the wire, reading cost (`python bench/bench_gamepad.py`), "
            f"{datetime.date.today().isoformat()}\n"
            f"Machine: {machine()}. Shared with other sessions' tests while it ran. A recorded-stream pad "
            f"(pipe, struct input_event) read by the gamepad service; LinkPump sending MANUAL_CONTROL at "
            f"{CONTROL_HZ:.0f} Hz over a VehicleLink to `python -m rov_hil.firmware_sim` on a pty.\n\n"
            f"| figure | result | bar |\n|---|---|---|\n{table}\n\n"
            "The stick's latency is the steady tick's by design (ArduSub's pilot-input failsafe wants a "
            "steady stream, not bursts): uniform over one 50 ms period. An unplug does not wait for the "
            "tick: the service's read fails at once and the link loop sends neutral on its next pass.\n")
    print(text)
    if not args.no_results:
        append_results(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
