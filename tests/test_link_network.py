"""`hil run --connect URL`: the vehicle over UDP and TCP, as a field ROV behind an Ethernet
tether and a router is reached, with the same console, .tlog and recording as a serial port,
and the same one-line errors."""

from __future__ import annotations

import asyncio
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from rov_hil.cli.main import main
from rov_hil.console import rrd_check
from rov_hil.console.app import build_app
from rov_hil.console.widgets import DepthGauge, StatusPanel
from rov_hil.errors import UserError
from rov_hil.link.flightlog import read_flight
from rov_hil.link.frame_codec import Codec, FrameParser
from rov_hil.link.network import TcpPort, UdpInPort, parse_endpoint
from rov_hil.link.serial_port import PortLost
from rov_hil.link.vehicle_link import VehicleLink
from rov_hil.telemetry import (
    MAV_AUTOPILOT_GENERIC,
    MAV_STATE_STANDBY,
    MAV_TYPE_GCS,
    MAV_TYPE_SUBMARINE,
    Heartbeat,
    ServoOutputRaw,
)


def free_port(kind=socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def hil_run(*args, timeout=90) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rov_hil.cli.main", "run", *args], capture_output=True, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL)


@pytest.fixture
def forwarded(tmp_path):
    """The emulated firmware behind a UDP forward, as a user starts it: `hil run --sim
    --udp-out 127.0.0.1:PORT` in its own process. Yields PORT, where it sends."""
    port = free_port()
    vehicle = subprocess.Popen([sys.executable, "-m", "rov_hil.cli.main", "run", "--sim", "--udp-out",
                                f"127.0.0.1:{port}", "--headless", "--duration", "120", "--no-rrd",
                                "--tlog", str(tmp_path / "vehicle.tlog")],
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)
    try:
        yield port
    finally:
        vehicle.send_signal(signal.SIGTERM)
        _, err = vehicle.communicate(timeout=30)
    assert vehicle.returncode == 0, err


def test_hil_run_connect_flies_the_emulated_vehicle_over_udp_with_its_tlog_and_recording(forwarded, tmp_path):
    tlog = tmp_path / "ground.tlog"
    out = hil_run("--connect", f"udpin:127.0.0.1:{forwarded}", "--script", "turn", "--tlog", str(tlog),
                  "--connect-timeout", "10")
    assert out.returncode == 0, out.stderr
    assert f"vehicle MANUAL disarmed on udpin:127.0.0.1:{forwarded}; tlog {tlog}" in out.stdout
    assert "turn: " in out.stdout and "yaw rate" in out.stdout, out.stdout
    flight = read_flight(tlog)
    assert flight.vehicle.key == (1, 1) and flight.reading.clean
    assert flight.gcs_commands > 0  # our MANUAL_CONTROL and commands, in the log both ways
    assert (flight.servo.values != 0).any()  # it flew: relays switched on the turn
    ok, msg = rrd_check.verify(tlog.with_suffix(".rrd"))
    assert ok, msg


def test_the_console_flies_over_a_network_link(forwarded, tmp_path):
    link = VehicleLink.connect(parse_endpoint(f"udpin:127.0.0.1:{forwarded}"), tlog=tmp_path / "console.tlog")
    try:
        link.wait_heartbeat(10.0)
        app = build_app(link)

        async def until(pilot, condition, timeout_s: float) -> bool:
            deadline = time.monotonic() + timeout_s
            while time.monotonic() < deadline and not condition():
                await pilot.pause(0.05)
            return condition()

        levels = []  # every relay state the console's link thread read
        poll = link.poll

        def spied_poll(timeout_s: float = 0.05):
            frames = poll(timeout_s)
            levels.extend(f.record.levels for f in frames if isinstance(f.record, ServoOutputRaw))
            return frames

        link.poll = spied_poll

        def forward() -> bool:
            return any(lv[:2] == (1, 1) for lv in levels)

        async def scenario():
            async with app.run_test(size=(120, 36)) as pilot:
                status = app.screen.query_one(StatusPanel)
                assert await until(pilot, lambda: status.heard and app.screen.query_one(DepthGauge).depth_m
                                   is not None, 10.0)
                assert status.mode == "MANUAL"
                await pilot.press("A")
                await pilot.press("y")
                assert await until(pilot, lambda: status.armed, 10.0)
                deadline = time.monotonic() + 15.0  # a held key, on a loaded machine: repeats come slowly
                while time.monotonic() < deadline and not forward():
                    await pilot.press("w")
                    await pilot.pause(0.04)
                assert forward()  # both main relays forward: the demand went over UDP and the firmware acted

        asyncio.run(scenario())
    finally:
        link.close()


def one_line(capsys, *argv) -> str:
    capsys.readouterr()
    assert main(["run", *argv]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1, err
    assert err[0].startswith("hil run: ")
    return err[0].removeprefix("hil run: ")


@pytest.mark.parametrize("url, message", [
    ("udp:0.0.0.0:14550", "--connect wants udpin:HOST:PORT, udpout:HOST:PORT or tcp:HOST:PORT"),
    ("tcp:127.0.0.1", "--connect wants udpin:HOST:PORT"),
    ("udpin:127.0.0.1:qgc", "--connect udpin:127.0.0.1:qgc: the port must be a number, got 'qgc'"),
    ("udpout:127.0.0.1:70000", "--connect udpout:127.0.0.1:70000: the port must be 1..65535, got 70000"),
    ("udpin:no-such-host.invalid:14550", "udpin:no-such-host.invalid:14550: cannot resolve host"),
    ("udpin:192.0.2.1:14550", "udpin:192.0.2.1:14550: 192.0.2.1 is not an address of this machine"),
])
def test_a_bad_url_is_one_line(capsys, tmp_path, url, message):
    assert one_line(capsys, "--connect", url, "--tlog", str(tmp_path / "x.tlog"), "--no-rrd").startswith(message)


def test_a_refused_tcp_connection_is_one_line(capsys, tmp_path):
    port = free_port(socket.SOCK_STREAM)
    line = one_line(capsys, "--connect", f"tcp:127.0.0.1:{port}", "--tlog", str(tmp_path / "x.tlog"), "--no-rrd")
    assert line == (f"tcp:127.0.0.1:{port}: connection refused: nothing listens on TCP 127.0.0.1:{port} "
                    "(start MAVProxy's tcpin or mavlink-router there)")


def test_no_heartbeat_on_a_udp_port_is_one_line(capsys, tmp_path):
    port = free_port()
    line = one_line(capsys, "--connect", f"udpin:127.0.0.1:{port}", "--connect-timeout", "0.5",
                    "--tlog", str(tmp_path / "x.tlog"), "--no-rrd")
    assert line == (f"no heartbeat from a vehicle on udpin:127.0.0.1:{port} within 0.5 s: nothing arrived on UDP "
                    f"127.0.0.1:{port}: is the vehicle or its router sending to this machine and port?")


def test_sending_to_a_udp_port_nobody_serves_is_one_line(capsys, tmp_path):
    port = free_port()
    line = one_line(capsys, "--connect", f"udpout:127.0.0.1:{port}", "--connect-timeout", "1",
                    "--tlog", str(tmp_path / "x.tlog"), "--no-rrd")
    assert line == (f"no heartbeat from a vehicle on udpout:127.0.0.1:{port} within 1 s: nothing listens on UDP "
                    f"127.0.0.1:{port} (refused): start the router or MAVProxy's udpin there")


def test_a_udp_port_in_use_is_one_line(capsys, tmp_path):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))
        port = busy.getsockname()[1]
        line = one_line(capsys, "--connect", f"udpin:127.0.0.1:{port}", "--tlog", str(tmp_path / "x.tlog"), "--no-rrd")
    assert line.startswith(f"udpin:127.0.0.1:{port}: UDP port {port} is in use")


def test_baud_does_not_apply_to_a_network_link(capsys, tmp_path):
    line = one_line(capsys, "--connect", "udpin:127.0.0.1:14550", "--baud", "57600", "--tlog", str(tmp_path / "x.tlog"))
    assert line == "--baud applies to a serial --port; a network link (--connect) has none"


class HeartbeatServer:
    """A TCP MAVLink server (what MAVProxy's tcpin is to a client): sends a submarine's
    HEARTBEAT every 50 ms to whoever is connected and keeps what it receives; drop() closes
    the connection, and the next client is served again."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(1)
        self.port = self.sock.getsockname()[1]
        self.received = FrameParser(Codec(0, 0))
        self.heard: list = []
        self.connections = 0
        self._drop = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        codec = Codec(1, 1)
        self.sock.settimeout(0.1)
        while not self._stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except TimeoutError:
                continue
            self.connections += 1
            self._drop.clear()
            conn.settimeout(0.05)
            with conn:
                while not (self._stop.is_set() or self._drop.is_set()):
                    try:
                        conn.sendall(codec.encode(Heartbeat(MAV_TYPE_SUBMARINE, MAV_AUTOPILOT_GENERIC, 0, 19,
                                                            MAV_STATE_STANDBY)))
                        data = conn.recv(4096)
                        self.heard += self.received.feed(data)
                    except TimeoutError:
                        continue
                    except OSError:
                        break

    def drop(self) -> None:
        self._drop.set()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self.sock.close()


def test_a_tcp_link_that_drops_is_said_and_opened_again_when_the_server_serves_again():
    server = HeartbeatServer()
    link = VehicleLink.connect(parse_endpoint(f"tcp:127.0.0.1:{server.port}"), heartbeat_period_s=0.1)
    try:
        assert isinstance(link.port, TcpPort)
        assert link.wait_heartbeat(5.0).type == MAV_TYPE_SUBMARINE
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and not any(isinstance(f.record, Heartbeat) for f in server.heard):
            link.poll(0.05)
        assert any(isinstance(f.record, Heartbeat) and f.record.type == MAV_TYPE_GCS for f in server.heard)
        server.drop()
        with pytest.raises(PortLost, match=r"lost the TCP connection tcp:127\.0\.0\.1:\d+: the server closed it"):
            while time.monotonic() < deadline + 5:
                link.poll(0.05)
        assert not link.health().connected
        while time.monotonic() < deadline + 10 and not (link.connected and link.reconnects == 1):
            link.poll(0.05)
        assert link.reconnects == 1 and server.connections == 2
        notes = link.take_notices()
        assert any("the server closed it; reconnecting when it is back" in n for n in notes), notes
        assert any(n.startswith(f"reconnected to tcp:127.0.0.1:{server.port} after ") for n in notes), notes
        assert link.wait_heartbeat(2.0).type == MAV_TYPE_SUBMARINE
    finally:
        link.close()
        server.close()


def test_mission_upload_takes_a_network_link_too(forwarded, tmp_path, capsys):
    mission = tmp_path / "survey.toml"
    assert main(["mission", "lawnmower", "--out", str(mission), "--lanes", "2"]) == 0
    capsys.readouterr()
    assert main(["mission", "upload", str(mission), "--connect", f"udpin:127.0.0.1:{forwarded}",
                 "--connect-timeout", "10"]) == 0
    assert capsys.readouterr().out.startswith("uploaded 4 waypoints (5 items)")  # 2 lanes: 4 turning points


def test_an_unknown_kind_of_link_is_refused_before_anything_opens():
    with pytest.raises(UserError, match="--connect wants"):
        parse_endpoint("serial:/dev/ttyACM0:115200")


def test_hil_run_connect_flies_through_a_real_mavproxy_over_tcp_and_udp(mavproxy):
    tool = Path(__file__).resolve().parents[1] / "tools" / "mavproxy_check.py"
    out = subprocess.run([sys.executable, str(tool), mavproxy, "--forward"], capture_output=True, text=True,
                         timeout=300, stdin=subprocess.DEVNULL)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]
    last = out.stdout.strip().splitlines()[-1]
    assert last.startswith("OK: turn flown over tcp:127.0.0.1:") and "dive flown over udpout:127.0.0.1:" in last


def test_udpin_talks_to_the_first_sender_and_lets_another_take_over_only_once_it_is_silent():
    port = UdpInPort(parse_endpoint(f"udpin:127.0.0.1:{free_port()}"))
    port.PEER_HOLD_S = 0.3
    address = ("127.0.0.1", int(port.path.rsplit(":", 1)[1]))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as first, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as second:
        first.bind(("127.0.0.1", 0))
        second.bind(("127.0.0.2", 0))  # another address on this host, as another machine would be
        for s in (first, second):
            s.settimeout(1.0)
        try:
            assert port.read() == b""
            port.write(b"lost")  # nobody heard yet: nothing to send to
            assert port.unsent == 1
            first.sendto(b"vehicle", address)
            time.sleep(0.05)
            second.sendto(b"stranger", address)
            time.sleep(0.05)
            assert port.read() == b"vehicle" and port.ignored == 1
            port.write(b"command")
            assert first.recv(100) == b"command"
            time.sleep(0.4)  # the first has gone quiet: the next sender is the peer now
            second.sendto(b"router", address)
            time.sleep(0.05)
            assert port.read() == b"router"
            port.write(b"command")
            assert second.recv(100) == b"command"
        finally:
            port.close()


def test_udpin_on_every_interface_warns_that_the_network_can_reach_it():
    port = UdpInPort(parse_endpoint(f"udpin:0.0.0.0:{free_port()}"))
    try:
        assert port.warning.startswith(f"warning: udpin:0.0.0.0:{port.path.rsplit(':', 1)[1]} takes the vehicle")
        assert "--signing-key" in port.warning
    finally:
        port.close()
    local = UdpInPort(parse_endpoint(f"udpin:127.0.0.1:{free_port()}"))
    try:
        assert local.warning is None
    finally:
        local.close()
