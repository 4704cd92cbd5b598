"""`hil replay`: any recorded flight becomes a .rrd, and plays through the console."""

from __future__ import annotations

import asyncio
import time

import pytest

from rov_hil.cli.main import main
from rov_hil.console import rrd_check
from rov_hil.console.app import build_app
from rov_hil.console.replay import ReplayLink
from rov_hil.console.widgets import DepthGauge, LinkBanner, StatusPanel, ThrusterPanel
from rov_hil.telemetry import Attitude


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    tlog = tmp_path_factory.mktemp("replay") / "flight.tlog"
    assert main(["sim", "--programme", "mixed", "--duration", "4", "--out", str(tlog)]) == 0
    return tlog


def test_replay_writes_the_rrd_beside_the_tlog(flight, capsys):
    assert main(["replay", str(flight)]) == 0
    rrd = flight.with_suffix(".rrd")
    assert rrd.exists()
    out = capsys.readouterr().out
    assert "poses" in out and str(rrd) in out
    ok, msg = rrd_check.verify(rrd)
    assert ok, msg
    n_att = sum(isinstance(f.record, Attitude) for f in ReplayLink(flight).frames())
    poses = [r for r in rrd_check.entity_rows(rrd, "/world/vehicle") if r.times]
    assert len(poses) == n_att


def test_replay_out_names_the_file(flight, tmp_path):
    (tmp_path / "elsewhere").mkdir()  # an --out folder must exist: a mistyped one is never made
    out = tmp_path / "elsewhere" / "x.rrd"
    assert main(["replay", str(flight), "--out", str(out)]) == 0
    assert out.exists()


def test_replay_keeps_the_recording_a_run_wrote_beside_its_log(flight, tmp_path, capsys):
    tlog = tmp_path / "run.tlog"
    tlog.write_bytes(flight.read_bytes())
    run_rrd = tlog.with_suffix(".rrd")
    run_rrd.write_bytes(b"the run's own recording")
    assert main(["replay", str(tlog)]) == 0
    assert run_rrd.read_bytes() == b"the run's own recording"
    assert (tmp_path / "run-2.rrd").exists()
    assert "run-2.rrd" in capsys.readouterr().out


def test_replay_refuses_a_file_that_is_not_a_flight_log(tmp_path, capsys):
    text = tmp_path / "notes.tlog"
    text.write_text("hello, not a flight log\n")
    assert main(["replay", str(text)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "notes.tlog: not a flight log" in err[0]
    assert not text.with_suffix(".rrd").exists()


def test_replay_errors_are_one_line(tmp_path, capsys):
    assert main(["replay", str(tmp_path / "missing.tlog")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "no such flight log" in err
    assert main(["replay", str(tmp_path / "missing.tlog"), "--out", "x.txt"]) == 2


def test_a_damaged_log_is_replayed_up_to_the_damage(flight, tmp_path, capsys):
    damaged = tmp_path / "damaged.tlog"
    data = flight.read_bytes()
    damaged.write_bytes(data[: len(data) // 2] + b"\x00garbage\xfd\x09" + data[len(data) // 2 : -7])
    assert main(["replay", str(damaged)]) == 0
    assert "damage" in capsys.readouterr().err
    assert damaged.with_suffix(".rrd").exists()


def test_replay_link_releases_frames_at_the_recorded_pace(flight):
    now = [0.0]
    link = ReplayLink(flight, clock=lambda: now[0], speed=2.0)
    first = link.poll(0.0)
    assert first  # the first records are due at once
    now[0] = 0.5  # 1 s of flight at 2x
    frames = link.poll(0.0)
    n_att = sum(isinstance(f.record, Attitude) for f in first + frames)
    assert 45 <= n_att <= 55  # ATTITUDE at 50 Hz
    health = link.health()
    assert health.connected and health.heartbeat_age_s is not None and health.rates_hz
    link.send(object())  # a replay sends nothing, and says nothing about it
    link.close()


def test_the_console_plays_a_replay_read_only(flight):
    link = ReplayLink(flight, speed=4.0)
    app = build_app(link, read_only=True)

    async def scenario():
        async with app.run_test(size=(120, 36)) as pilot:
            deadline = time.monotonic() + 5
            status = app.screen.query_one(StatusPanel)
            while time.monotonic() < deadline and app.screen.query_one(DepthGauge).depth_m is None:
                await pilot.pause(0.05)
            assert app.screen.query_one(DepthGauge).depth_m is not None
            assert status.read_only and status.heard
            assert app.screen.query_one(ThrusterPanel).servo_us is not None
            await pilot.press("A")  # no arming in a replay
            await pilot.pause(0.1)
            assert type(app.screen).__name__ == "MainScreen"
            assert app.pump.controls_sent == 0

    asyncio.run(scenario())


def test_the_console_says_the_replay_finished_not_link_lost(tmp_path):
    tlog = tmp_path / "short.tlog"
    assert main(["sim", "--programme", "turn", "--duration", "1", "--out", str(tlog)]) == 0
    link = ReplayLink(tlog, speed=4.0)
    app = build_app(link, read_only=True)

    async def scenario():
        async with app.run_test(size=(120, 36)) as pilot:
            banner = app.screen.query_one(LinkBanner)
            deadline = time.monotonic() + 8
            while time.monotonic() < deadline and not banner.has_class("-ended"):
                await pilot.pause(0.05)
            assert banner.has_class("-ended") and not banner.has_class("-lost")
            assert "REPLAY FINISHED" in str(banner.render())
            await pilot.pause(4.5 / 4.0 + 0.5)  # past the 3 s a lost heartbeat would take, at 4x
            assert not banner.has_class("-lost")

    asyncio.run(scenario())
