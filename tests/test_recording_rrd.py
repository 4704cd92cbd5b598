"""The Rerun recording, read back with rerun's own CLI (`rerun rrd verify|print`).

A flight of the emulated firmware is recorded the way a run records it (the console's link
loop feeding the Recorder), then the .rrd's pose rows are compared with the ATTITUDE,
SCALED_PRESSURE2 and LOCAL_POSITION_NED messages in the run's .tlog, in count and value.
"""

from __future__ import annotations

import asyncio
import json
import math
import subprocess
import time

import numpy as np
import pytest

from rov_hil.console import rrd_check
from rov_hil.console.app import build_app
from rov_hil.link.pty_pair import SimVehicle
from rov_hil.link.tlog import read_tlog
from rov_hil.link.vehicle_link import VehicleLink
from rov_hil.model.vehicle import load_vehicle
from rov_hil.recording import (
    VehicleClock,
    open_recorder,
    quaternion_xyzw,
    recorder_for_run,
    rerun_cli,
    rrd_path_for,
)
from rov_hil.telemetry import VEHICLE_SYSTEM, Attitude, LocalPositionNed, ScaledPressure2, ServoOutputRaw


def expected_poses(tlog):
    """(t, translation, quaternion) per ATTITUDE, by the recorder's documented rule: north/east
    of the latest LOCAL_POSITION_NED, down of the latest SCALED_PRESSURE2 depth."""
    ne, depth, pos_down = None, None, None
    rows = []
    for e in read_tlog(tlog):
        f = e.frame
        if f.src_system != VEHICLE_SYSTEM:
            continue
        r = f.record
        if isinstance(r, ScaledPressure2):
            depth = r.depth_m
        elif isinstance(r, LocalPositionNed):
            ne, pos_down = (r.x_m, r.y_m), r.z_m
        elif isinstance(r, Attitude):
            n, east = ne or (0.0, 0.0)
            down = depth if depth is not None else (pos_down or 0.0)
            rows.append((r.time_boot_ms / 1000.0, (n, east, down), quaternion_xyzw(r.roll_rad, r.pitch_rad, r.yaw_rad)))
    return rows


def recorded_poses(rrd):
    rows = [r for r in rrd_check.entity_rows(rrd, "/world/vehicle") if "vehicle_time" in r.times]
    rows.sort(key=lambda r: r.times["vehicle_time"])
    return [(r.times["vehicle_time"], r.values["Transform3D:translation"][0], r.values["Transform3D:quaternion"][0])
            for r in rows]


def assert_poses_match(rrd, tlog):
    want = expected_poses(tlog)
    got = recorded_poses(rrd)
    assert len(want) > 50
    assert len(got) == len(want)
    for (tw, pw, qw), (tg, pg, qg) in zip(want, got):
        assert tg == pytest.approx(tw, abs=1e-6)  # the vehicle's clock is the timeline
        assert pg == pytest.approx(pw, abs=1e-4)  # float32 in the file
        assert qg == pytest.approx(qw, abs=1e-5)


def test_a_console_run_records_an_rrd_whose_poses_match_the_telemetry(tmp_path):
    tlog = tmp_path / "flight.tlog"
    with SimVehicle(speed=1.0) as sim:
        link = VehicleLink.open(sim.path, sim.baud, tlog=tlog)
        recorder = open_recorder(rrd_path_for(tlog), vehicle=load_vehicle())
        app = build_app(link, recorder=recorder)

        async def scenario():
            async with app.run_test(size=(120, 36)) as pilot:
                await pilot.pause(0.5)
                await pilot.press("A")
                await pilot.press("y")
                end = time.monotonic() + 2.5
                while time.monotonic() < end:  # fly forward for a while
                    await pilot.press("w")
                    await pilot.pause(0.04)
            app.stop_event.set()

        asyncio.run(scenario())
        deadline = time.monotonic() + 3
        while any(not w.is_finished for w in app.workers) and time.monotonic() < deadline:
            time.sleep(0.02)
        recorder.close()
        link.close()
    rrd = tmp_path / "flight.rrd"
    ok, msg = rrd_check.verify(rrd)
    assert ok, msg
    assert_poses_match(rrd, tlog)
    # the relays flew forward and the time series recorded it
    relays = [r.values["Scalars:scalars"] for r in rrd_check.entity_rows(rrd, "/plots/relays") if r.times]
    n_servo = sum(isinstance(e.frame.record, ServoOutputRaw) and e.frame.src_system == VEHICLE_SYSTEM
                  for e in read_tlog(tlog))
    assert len(relays) == n_servo and [1.0, 1.0, 0.0] in relays


def test_the_static_scene_is_the_vehicle_at_its_real_dimensions(tmp_path):
    tlog = tmp_path / "sim.tlog"
    _sim(tlog, 3.0)
    from rov_hil.console.replay import tlog_to_rrd

    rrd, frames, poses = tlog_to_rrd(tlog)
    assert rrd == tmp_path / "sim.rrd" and poses > 100
    v = load_vehicle()
    hull = rrd_check.entity_rows(rrd, "/world/vehicle/hull")
    assert len(hull) == 1 and not hull[0].times  # static, logged once
    half = hull[0].values["Boxes3D:half_sizes"][0]
    assert half == pytest.approx([v.length_m / 2, v.overall_width_m / 2, v.height_with_floats_m / 2], abs=1e-6)
    axes = {r.values["ViewCoordinates:xyz"][0][0] for r in rrd_check.entity_rows(rrd, "/world/vehicle")
            if "ViewCoordinates:xyz" in r.values}
    assert axes  # FRD body axes are declared
    arrows = [r for r in rrd_check.entity_rows(rrd, "/world/vehicle/thrusters") if r.times]
    assert arrows and len(arrows[0].values["Arrows3D:vectors"]) == len(v.thrusters)
    assert rrd_check.entity_rows(rrd, "/world/trajectory/0000")
    for entity in ("/plots/depth", "/plots/heading", "/plots/attitude", "/plots/relays"):
        assert [r for r in rrd_check.entity_rows(rrd, entity) if r.times], entity
    assert "/viewport" in rrd_check.stats(rrd)  # the default blueprint travels with the file
    assert_poses_match(rrd, tlog)


def _sim(tlog, seconds):
    """A headless simulated flight, through `hil sim`."""
    from rov_hil.cli.main import main

    assert main(["sim", "--programme", "mixed", "--duration", str(seconds), "--out", str(tlog)]) == 0


def test_thruster_arrows_are_as_long_as_the_nominal_force(tmp_path):
    v = load_vehicle()
    rec = open_recorder(tmp_path / "a.rrd", vehicle=v)
    # full supply forward: k * (V - deadband)
    assert rec.thrust_N(12.0) == pytest.approx(v.k_N_per_V * (12.0 - v.deadband_V))
    assert rec.thrust_N(1.0) == 0.0
    assert rec.thrust_N(-12.0) == pytest.approx(-v.k_N_per_V * (12.0 - v.deadband_V) * v.reverse_ratio)
    rec.close()


def test_the_vehicle_clock_survives_reboots_and_the_servo_time_wrap():
    c = VehicleClock()
    assert c.ms(1000) == 1.0 and c.ms(2000) == 2.0
    assert c.ms(10) == pytest.approx(3.0)  # reboot: continues 1 s after the last time
    assert c.ms(1010) == pytest.approx(4.0)
    w = VehicleClock()
    w.ms(4_294_000)  # just before the 32-bit microsecond wrap
    assert w.usec32((4_295_100_000) & 0xFFFFFFFF) == pytest.approx(4295.1, abs=1e-6)


def test_runs_record_beside_the_tlog_unless_told_not_to(tmp_path):
    r = recorder_for_run(tmp_path / "logs" / "run1.tlog")
    assert r.path == tmp_path / "logs" / "run1.rrd"
    r.close()
    assert (tmp_path / "logs" / "run1.rrd").exists()
    assert recorder_for_run(tmp_path / "x.tlog", rrd=False) is None


def test_analytics_are_off():
    cli = rerun_cli()
    assert cli is not None
    rrd_check.run_cli("--version")
    out = subprocess.run([cli, "analytics", "config"], capture_output=True, text=True, timeout=30)
    start = out.stdout.find("{")
    config = json.loads(out.stdout[start:out.stdout.rfind("}") + 1])
    assert config["analytics_enabled"] is False


def test_quaternion_matches_the_zyx_euler_rotation():
    roll, pitch, yaw = 0.3, -0.2, 2.0
    x, y, z, w = quaternion_xyzw(roll, pitch, yaw)
    # rotate the body x axis and compare with the ZYX rotation matrix's first column
    r00 = 1 - 2 * (y * y + z * z)
    r10 = 2 * (x * y + w * z)
    r20 = 2 * (x * z - w * y)
    assert np.allclose([r00, r10, r20], [math.cos(yaw) * math.cos(pitch), math.sin(yaw) * math.cos(pitch),
                                         -math.sin(pitch)])


def test_a_threaded_recorder_folds_on_its_own_thread_and_the_caller_only_queues(tmp_path):
    from rov_hil.telemetry import VEHICLE_COMPONENT, Frame, StatusText

    rrd = tmp_path / "threaded.rrd"
    recorder = open_recorder(rrd, vehicle=load_vehicle())  # as a run opens it: threaded
    frames = [Frame(Attitude(20 * i, 0.0, 0.0, 0.001 * i, 0.0, 0.0, 0.0), VEHICLE_SYSTEM, VEHICLE_COMPONENT, 0, b"")
              for i in range(1, 5001)]
    frames.append(Frame(StatusText(4, "battery low"), VEHICLE_SYSTEM, VEHICLE_COMPONENT, 0, b""))
    recorder.on_frames(frames)
    assert recorder.folds == 0 and recorder.pending == len(frames)  # nothing folded on the caller's thread
    deadline = time.monotonic() + 10
    while recorder.folds == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert recorder.folds >= 1 and recorder.pending == 0
    recorder.close()
    assert recorder.errors == []
    poses = recorded_poses(rrd)
    assert len(poses) == 5000 and poses[-1][0] == pytest.approx(100.0)
    texts = [r.values for r in rrd_check.entity_rows(rrd, "/log") if r.times]
    assert any("battery low" in str(v) for v in texts)
