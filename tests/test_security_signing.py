"""MAVLink 2 signing end to end: with a key, only the holder of the key commands the vehicle
(the emulated firmware, and the compiled firmware on the emulated board: `target`).

The firmware refuses unsigned, wrongly signed and replayed command messages (ROV-LINK.md:
HEARTBEAT and requests for data may still come unsigned), says so in a STATUSTEXT the
console shows, and counts them in SYS_STATUS.errors_comm. Signatures are checked without
any state change until one verifies, so neither a forged frame with a huge timestamp nor
the parser's resynchronisation can lock the real ground station out.
"""

from __future__ import annotations

import asyncio
import os
import subprocess
import sys
import time

import pytest

from rov_hil.cli.headless import status_line
from rov_hil.link.frame_codec import Codec, FrameParser
from rov_hil.link.pty_pair import PtyPair, collect, sim_link
from rov_hil.link.signing import generate_key_file
from rov_hil.link.tlog import read_tlog
from rov_hil.link.vehicle_link import LinkTimeout, VehicleLink
from rov_hil.telemetry import (
    MAV_AUTOPILOT_INVALID,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_RESULT_ACCEPTED,
    MAV_STATE_ACTIVE,
    MAV_TYPE_GCS,
    CommandAck,
    CommandLong,
    Heartbeat,
    ParamRequestRead,
    StatusText,
    SysStatus,
)

KEY = bytes(range(32))
OTHER_KEY = bytes(range(100, 132))
ARM = CommandLong(MAV_CMD_COMPONENT_ARM_DISARM, (1.0,) + (0.0,) * 6, 1, 1)
GCS_HEARTBEAT = Heartbeat(MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE)
SPEED = 5.0


def vehicle_codec() -> Codec:
    codec = Codec(1, 1)
    codec.enable_signing(KEY, allow_unsigned=lambda name: name in ("HEARTBEAT", "PARAM_REQUEST_READ"))
    return codec


def signed_gcs(key: bytes = KEY) -> Codec:
    codec = Codec(255, 190)
    codec.enable_signing(key)
    return codec


# --- the check itself, on the parser ---------------------------------------------------------


def test_a_forged_frame_with_a_huge_timestamp_does_not_lock_out_the_real_sender():
    parser = FrameParser(vehicle_codec())
    forger = signed_gcs(OTHER_KEY)
    forger.mav.signing.timestamp = 2**48 - 100  # as far in the future as the field goes
    assert parser.feed(forger.encode(ARM)) == []
    assert parser.stats.bad_signature_rejects == 1
    real = parser.feed(signed_gcs().encode(ARM))
    assert [f.record for f in real] == [ARM]  # pymavlink's check_signature would refuse this one
    assert real[0].signed


def test_a_captured_signed_command_sent_again_is_refused_as_a_replay():
    parser = FrameParser(vehicle_codec())
    captured = signed_gcs().encode(ARM)
    assert len(parser.feed(captured)) == 1
    assert parser.feed(captured) == []
    assert (parser.stats.replay_rejects, parser.stats.last_reject) == (1, "replayed COMMAND_LONG from 255/190")


def test_resynchronising_over_a_signed_frame_does_not_spend_its_timestamp():
    # A false start (a header whose length reaches past the bytes so far) makes the parser look
    # ahead for the next valid frame; that look must not record the frame's signing timestamp,
    # or the frame itself would then be refused as a replay.
    parser = FrameParser(vehicle_codec())
    frame = signed_gcs().encode(ARM)
    got = parser.feed(bytes([0xFD, 200, 0, 0, 0]) + frame)
    assert [f.record for f in got] == [ARM]
    assert parser.stats.signature_rejects == 0


def test_unsigned_and_wrongly_signed_commands_are_refused_but_heartbeats_and_data_requests_pass():
    parser = FrameParser(vehicle_codec())
    plain = Codec(255, 190)
    assert parser.feed(plain.encode(ARM)) == []
    assert parser.feed(signed_gcs(OTHER_KEY).encode(ARM)) == []
    ok = parser.feed(plain.encode(GCS_HEARTBEAT) + plain.encode(ParamRequestRead("FS_GCS_TIMEOUT")))
    assert [type(f.record) for f in ok] == [Heartbeat, ParamRequestRead]
    st = parser.stats
    assert (st.unsigned_rejects, st.bad_signature_rejects, st.signature_rejects) == (1, 1, 2)
    assert st.bad_bytes == 0  # refused frames are well-formed frames, not garbage


# --- against the emulated firmware over a pty ------------------------------------------------


def texts(frames) -> list[str]:
    return [f.record.text for f in frames if isinstance(f.record, StatusText) and f.src_system == 1]


def test_unsigned_arm_command_is_refused_when_signing_and_the_refusal_is_reported(target):
    with target.link(speed=SPEED, signing_key_text=KEY.hex()) as (sim, link):
        with pytest.raises(LinkTimeout, match="no COMMAND_ACK"):
            link.command(MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), timeout_s=0.4, retries=0)
        frames = collect(link, 2.5 / sim.speed)
        assert not link.latest(Heartbeat).armed
        assert "Signing refused 1: unsigned COMMAND_LONG" in texts(frames)
        assert [f.record for f in frames if isinstance(f.record, SysStatus)][-1].errors_comm >= 1


def test_arm_command_signed_with_another_key_is_refused(target):
    with target.link(speed=SPEED, signing_key=OTHER_KEY, signing_key_text=KEY.hex()) as (sim, link):
        got = link.wait_for(lambda f: isinstance(f.record, CommandAck), 0.5, before=lambda: link.send(ARM))
        assert got is None
        frames = collect(link, 1.5 / sim.speed)
        assert "Signing refused 1: bad signature COMMAND_LONG" in texts(frames)
        assert not link.latest(Heartbeat).armed


def test_replayed_arm_command_is_refused_when_signing(target):
    with target.link(speed=SPEED, signing_key=KEY, signing_key_text=KEY.hex()) as (sim, link):
        captured = link.codec.encode(ARM)  # what a listener on the line records
        ack = link.wait_for(lambda f: isinstance(f.record, CommandAck), 2.0, before=lambda: link.port.write(captured))
        assert ack is not None and ack.record.result == MAV_RESULT_ACCEPTED
        assert link.disarm().result == MAV_RESULT_ACCEPTED
        again = link.wait_for(lambda f: isinstance(f.record, CommandAck), 0.6, before=lambda: link.port.write(captured))
        assert again is None
        frames = collect(link, 1.5 / sim.speed)
        assert not link.latest(Heartbeat).armed
        assert "Signing refused 1: replayed COMMAND_LONG" in texts(frames)


def test_a_forged_high_timestamp_frame_does_not_lock_out_the_real_gcs(target):
    with target.link(speed=SPEED, signing_key=KEY, signing_key_text=KEY.hex()) as (sim, link):
        forger = signed_gcs(OTHER_KEY)
        forger.mav.signing.timestamp = 2**48 - 100
        link.port.write(
            forger.encode(ARM) + forger.encode(CommandLong(MAV_CMD_COMPONENT_ARM_DISARM, (1.0,) + (0.0,) * 6, 1, 1, 1))
        )
        collect(link, 1.0 / sim.speed)
        assert not link.latest(Heartbeat).armed
        assert link.arm().result == MAV_RESULT_ACCEPTED  # the real ground station still commands
        assert link.param_set("FS_GCS_TIMEOUT", 7.0).value == 7.0


def test_signed_commands_are_obeyed_and_unsigned_heartbeats_and_param_requests_still_answered(target):
    with target.link(speed=SPEED, signing_key=KEY, signing_key_text=KEY.hex()) as (sim, link):
        assert link.arm().result == MAV_RESULT_ACCEPTED
        frames = collect(link, 1.5 / sim.speed)
        assert link.latest(Heartbeat).armed
        assert not any(t.startswith("Signing refused") for t in texts(frames))
    with target.link(speed=SPEED, signing_key_text=KEY.hex()) as (sim, link):  # no key here
        assert link.param_get("FS_GCS_TIMEOUT").value == 5.0
        assert len(link.param_list()) >= 20
        frames = collect(link, 2.5 / sim.speed)
        assert not any(t.startswith("Signing refused") for t in texts(frames))


def test_the_emulated_firmware_signs_what_it_sends():
    with sim_link(speed=SPEED, signing_key=KEY, signing_key_text=KEY.hex()) as (sim, link):
        frames = collect(link, 1.5 / SPEED)
        assert frames and all(f.signed for f in frames if f.src_system == 1)


def test_the_board_does_not_sign_and_the_ground_station_still_reads_it():
    # SHA-256 on the AVR costs ~21 ms a frame (firmware/INTERFACE.md): the board checks what it
    # receives but sends its 170 frames a second unsigned; the link accepts that from a vehicle
    # it has never heard signing.
    from rov_hil.simboard import board_link
    from rov_hil.simboard.testing import require_toolchain

    require_toolchain()
    with board_link(signing_key=KEY, board_key=KEY) as (board, link):
        frames = collect(link, 1.5)
        assert frames and not any(f.signed for f in frames if f.src_system == 1)
        assert link.arm().result == MAV_RESULT_ACCEPTED
        assert link.health().signature_rejects == 0


def test_the_console_shows_the_vehicle_refusing_an_unsigned_arm():
    from rov_hil.console.app import build_app

    with sim_link(speed=2.0, signing_key_text=KEY.hex()) as (sim, link):
        app = build_app(link)

        async def scenario():
            async with app.run_test(size=(120, 36)) as pilot:
                await pilot.pause(0.3)
                await pilot.press("A")
                await pilot.press("y")
                deadline = time.monotonic() + 5.0
                while time.monotonic() < deadline:
                    shown = [m.text for m in app.state.snapshot().messages]
                    if "Signing refused 1: unsigned COMMAND_LONG" in shown:
                        break
                    await pilot.pause(0.05)
                assert "Signing refused 1: unsigned COMMAND_LONG" in shown, shown
                assert not app.state.snapshot().armed

        asyncio.run(scenario())


def test_once_the_vehicle_is_heard_signing_the_ground_station_refuses_frames_forged_in_its_name():
    vehicle = vehicle_codec()
    hb = Heartbeat(12, 0, 1, 19, 3)
    with PtyPair() as pty:
        link = VehicleLink.open(pty.path, 115200, heartbeat_period_s=None, signing_key=KEY)
        try:
            pty.write_master(vehicle.encode(hb))
            first = collect(link, 0.2)
            armed_lie = Heartbeat(12, 0, 129, 19, 4)  # "armed", from someone without the key
            forger = Codec(1, 1)
            forger.enable_signing(OTHER_KEY)
            pty.write_master(Codec(1, 1).encode(armed_lie) + forger.encode(armed_lie))
            pty.write_master(vehicle.encode(hb))
            later = collect(link, 0.2)
        finally:
            link.close()
    assert [f.record for f in first] == [hb]
    assert [f.record for f in later] == [hb]
    h = link.health()
    assert h.signature_rejects == 2
    assert "refused 2 (signing)" in status_line(link, None, 1.0)


# --- hil keygen and --signing-key FILE on both ends --------------------------------------------


def test_hil_keygen_and_signing_key_file_sign_both_directions_of_a_run(tmp_path):
    key_file = tmp_path / "rov.key"
    made = subprocess.run(
        [sys.executable, "-m", "rov_hil.cli.main", "keygen", str(key_file)], capture_output=True, text=True, timeout=30
    )
    assert made.returncode == 0, made.stderr
    assert oct(key_file.stat().st_mode & 0o777) == "0o600"
    tlog = tmp_path / "signed.tlog"
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "rov_hil.cli.main",
            "run",
            "--sim",
            "--headless",
            "--no-rrd",
            "--speed",
            "4",
            "--duration",
            "1.5",
            "--signing-key",
            str(key_file),
            "--tlog",
            str(tlog),
        ],
        capture_output=True,
        text=True,
        timeout=60,
        stdin=subprocess.DEVNULL,
    )
    assert out.returncode == 0, out.stderr
    assert "refused" not in out.stdout
    assert not tlog.with_suffix(".rrd").exists()  # --no-rrd
    entries = list(read_tlog(tlog))
    by_source = {(e.frame.src_system, bool(e.frame.raw[2] & 1)) for e in entries}
    assert by_source == {(1, True), (255, True)}  # every frame both ways carries a signature
    checker = FrameParser(vehicle_codec())
    checker.codec.signing.key = bytes.fromhex(key_file.read_text().strip())
    verified = [f for e in entries for f in checker.feed(e.frame.raw)]
    assert len(verified) == len(entries) and all(f.signed for f in verified)


@pytest.mark.parametrize(
    "content, text",
    [(None, "no such signing key file"), ("not hex\n", "holds 64 hex digits"), ("abcd\n", "holds 64 hex digits")],
)
def test_a_missing_or_broken_key_file_is_one_line_and_exit_2(tmp_path, content, text):
    key_file = tmp_path / "k.key"
    if content is not None:
        key_file.write_text(content)
    for argv in (
        ["-m", "rov_hil.cli.main", "run", "--sim", "--headless"],
        ["-m", "rov_hil.firmware_sim", "--port", "fd:0"],
    ):
        out = subprocess.run(
            [sys.executable, *argv, "--signing-key", str(key_file)],
            capture_output=True,
            text=True,
            timeout=30,
            stdin=subprocess.DEVNULL,
        )
        lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
        assert out.returncode == 2 and len(lines) == 1 and text in lines[0], out.stderr


def test_generated_keys_are_distinct_and_owner_only(tmp_path):
    a = generate_key_file(tmp_path / "a.key")
    b = generate_key_file(tmp_path / "b.key")
    assert a != b and len(a) == 32
    assert os.stat(tmp_path / "a.key").st_mode & 0o077 == 0
