"""Opening a serial port: every failure a user meets is one line that says what to do."""

from __future__ import annotations

import os
import pwd

import pytest

from rov_hil.errors import UserError
from rov_hil.link.pty_pair import PtyPair
from rov_hil.link.serial_port import SerialPort
from rov_hil.link.vehicle_link import VehicleLink


def test_no_such_port_is_one_line_naming_the_port():
    with pytest.raises(UserError) as err:
        SerialPort("/dev/ttyACM_missing", 115200)
    msg = str(err.value)
    assert msg.startswith("no such port /dev/ttyACM_missing (")
    assert "\n" not in msg


def test_a_file_that_is_not_a_serial_port_is_named_as_such(tmp_path):
    f = tmp_path / "notes.txt"
    f.write_text("hello")
    with pytest.raises(UserError, match=r"notes.txt is not a serial port$"):
        SerialPort(str(f), 115200)


def test_a_port_held_by_another_program_is_reported_busy():
    with PtyPair() as pty:
        first = SerialPort(pty.path, 115200)
        try:
            with pytest.raises(UserError, match=rf"port {pty.path} is busy: another program has it open"):
                VehicleLink.open(pty.path, 115200)
        finally:
            first.close()
        SerialPort(pty.path, 115200).close()  # free again once the first one closed


def _open_in_child(path: str, as_user: str | None) -> str:
    """Open path with SerialPort in a forked child (optionally as another user); its message."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # child: no exec, so it needs no access to this venv as the other user
        try:
            os.close(r)
            if as_user is not None:
                pw = pwd.getpwnam(as_user)
                os.setgroups([])
                os.setgid(pw.pw_gid)
                os.setuid(pw.pw_uid)
            try:
                SerialPort(path, 115200).close()
                msg = "opened"
            except UserError as e:
                msg = str(e)
            os.write(w, msg.encode())
        finally:
            os._exit(0)
    os.close(w)
    with os.fdopen(r, "rb") as f:
        out = f.read().decode()
    os.waitpid(pid, 0)
    return out


def test_permission_denied_says_how_to_join_the_dialout_group():
    with PtyPair() as pty:
        if os.geteuid() == 0:
            # root opens anything: try as an unprivileged user, who may not open root's pty.
            msg = _open_in_child(pty.path, "nobody")
        else:
            os.chmod(pty.path, 0)
            msg = _open_in_child(pty.path, None)
    assert msg == (f"permission denied on {pty.path}: add yourself to the dialout group: "
                   "sudo usermod -aG dialout $USER, then log in again")


def test_a_bad_baud_rate_is_refused_before_opening():
    with pytest.raises(UserError, match="baud rate must be a positive whole number"):
        SerialPort("/dev/null", 0)


def test_the_emulated_firmware_serves_when_start_returns_or_says_why_it_could_not(tmp_path):
    """start() waits for the firmware's word that it serves (its first start compiles the law),
    so the first heartbeat follows at once; a firmware that cannot start is named in one line."""
    import time

    from rov_hil.link.pty_pair import SimVehicle
    from rov_hil.telemetry import Heartbeat

    with SimVehicle(speed=1.0) as sim:
        link = VehicleLink.open(sim.path, sim.baud)
        try:
            t0 = time.monotonic()
            assert isinstance(link.wait_heartbeat(timeout_s=3.0), Heartbeat)
            assert time.monotonic() - t0 < 2.0  # its 1 Hz heartbeat, not a load
        finally:
            link.close()
    broken = tmp_path / "broken.toml"
    broken.write_text("mass_kg = [")
    with pytest.raises(UserError, match=r"^the emulated firmware failed to start: firmware_sim: .*broken\.toml") as err:
        SimVehicle(vehicle=broken).start()
    assert "\n" not in str(err.value)
