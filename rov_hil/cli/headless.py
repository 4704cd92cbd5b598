"""`hil run` without the console: one status line a second, or a named script's metrics.

The status line: armed, mode, depth, heading, relays, link health (heartbeat age, message
rate, loss, bad bytes, the command round trip a REQUEST_MESSAGE measures every 2 s).
"""

from __future__ import annotations

import gc
import math
import time

RTT_PING_S = 2.0  # a REQUEST_MESSAGE this often measures the command round trip
MAV_CMD_REQUEST_MESSAGE, MSG_SYS_STATUS = 512, 1


def settle_heap() -> None:
    """Keep the start-up's objects (modules of Textual, Rerun, numpy, pymavlink's tables) out
    of the garbage collector's full passes: those never become garbage, and walking them
    made every full pass stop all threads, the link loop too, for 120-160 ms (measured in
    bench/bench_soak.py at 20x, where that is 3 vehicle seconds: the pilot-input failsafe);
    with them frozen a full pass takes 10-35 ms."""
    gc.collect()
    gc.freeze()


def emulator_name(sim) -> str:
    """What the run started: 'emulated firmware' (firmware_sim) or 'emulated board' (simboard)."""
    return getattr(sim, "description", "emulated firmware")


def fly_script(link, script: str, *, speed: float, recorder=None) -> None:
    """A named manoeuvre over the live link: metrics from telemetry (rov_hil.sim.scripts)."""
    from rov_hil.sim.scripts import run_script

    run_script(link, script, speed=speed, on_frames=recorder.on_frames if recorder is not None else None)


def fly_headless(link, bridge, sim, *, duration_s: float | None, recorder=None) -> int:
    """Status lines until duration_s (None: until interrupted); the emulator dying is a RunFailure."""
    from rov_hil.errors import RunFailure
    from rov_hil.link.serial_port import PortLost
    from rov_hil.telemetry import CommandLong, StatusText

    start = time.monotonic()
    end = start + duration_s if duration_s else math.inf
    next_status = start + 1.0
    next_ping = start
    while True:
        now = time.monotonic()
        if now >= end:
            break
        if now >= next_ping:
            # A request the firmware answers with an ACK and one SYS_STATUS: the status
            # line's command round trip (rtt) is measured, not left blank.
            next_ping = now + RTT_PING_S
            try:
                link.send(CommandLong(MAV_CMD_REQUEST_MESSAGE, (float(MSG_SYS_STATUS),) + (0.0,) * 6,
                                      link.target_system, link.target_component))
            except PortLost:
                pass  # the poll below notices and says so; the link reopens by itself
        try:
            frames = link.poll(min(0.02, max(0.0, end - now)))
        except PortLost:
            frames = []
            if sim is not None:
                _wait_for_exit(sim, 1.0)  # a vanished pty usually means the firmware died
        for note in link.take_notices():
            print(f"hil run: {note}", flush=True)
        if bridge is not None:
            bridge.update(frames)
        if recorder is not None and frames:
            recorder.on_frames(frames)
        for f in frames:
            if isinstance(f.record, StatusText) and f.src_system == link.target_system:
                print(f"vehicle: {f.record.text}", flush=True)
        if sim is not None and not sim.alive:
            raise RunFailure(f"the {emulator_name(sim)} exited: {sim.last_error() or 'no message'}")
        if now >= next_status:
            next_status += 1.0
            print(status_line(link, bridge, now - start), flush=True)
    return 0


def _wait_for_exit(sim, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while sim.alive and time.monotonic() < deadline:
        time.sleep(0.02)


def status_line(link, bridge, t_s: float) -> str:
    """armed, mode, depth, heading, relays, link health: one line."""
    from rov_hil.telemetry import Attitude, Heartbeat, ScaledPressure2, ServoOutputRaw, VfrHud

    hb = link.latest(Heartbeat)
    sp = link.latest(ScaledPressure2)
    att = link.latest(Attitude)
    hud = link.latest(VfrHud)
    srv = link.latest(ServoOutputRaw)
    h = link.health()
    state = ("ARMED" if hb.armed else "disarmed") + f" {hb.mode_name}" if hb else "no heartbeat"
    if hb is not None and hb.system_status == 5:
        state += " FAILSAFE"
    depth = f"{sp.depth_m:5.2f} m" if sp else "  -  "
    if att is not None:
        heading = f"{round(math.degrees(att.yaw_rad)) % 360:3d} deg"
    elif hud is not None:
        heading = f"{hud.heading_deg:3d} deg"
    else:
        heading = " - "
    relays = " ".join(f"{lv:+d}" if lv else " 0" for lv in srv.levels) if srv else "-"
    total = sum(h.rates_hz.values())
    hb_age = "never" if h.heartbeat_age_s is None else f"{h.heartbeat_age_s:.1f} s"
    rtt = "-" if h.command_rtt_s is None else f"{h.command_rtt_s * 1000:.0f} ms"
    line = (f"t {t_s:6.1f} s | {state} | depth {depth} | heading {heading} | relays {relays} | "
            f"link: hb {hb_age}, {total:.0f} msg/s, loss {h.loss_pct:.1f} %, bad {h.bad_bytes + h.crc_errors}, "
            f"rtt {rtt}")
    if h.signed:
        line += ", signed"
    if h.signature_rejects:
        line += f", refused {h.signature_rejects} (signing)"
    if not h.connected:
        line += " | DISCONNECTED, reconnecting"
    elif h.link_lost:
        line += " | LINK LOST"
    if bridge is not None:
        s = bridge.snapshot()
        n, e, d = s.position_ned_m
        line += f" | hil model N {n:.2f} E {e:.2f} D {d:.2f} m, {bridge.sensor_messages} HIL_SENSOR"
    return line
