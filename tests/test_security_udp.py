"""--udp-out: what comes back over the forward reaches the vehicle, so the forward listens on
loopback unless the target is on the network, takes datagrams from its target only, and
warns when it can be reached from the network."""

from __future__ import annotations

import socket
import subprocess
import sys

import pytest

from rov_hil.link.frame_codec import Codec
from rov_hil.link.network import UdpForward
from rov_hil.link.pty_pair import collect, sim_link
from rov_hil.telemetry import ParamRequestRead, ParamValue


def udp_listener(host: str = "127.0.0.1") -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind((host, 0))
    s.settimeout(2.0)
    return s


def test_a_forward_to_this_machine_listens_on_loopback_only():
    with udp_listener() as qgc:
        fwd = UdpForward("localhost", qgc.getsockname()[1])
        try:
            assert fwd.local_address[0] == "127.0.0.1"
            assert fwd.warning is None
        finally:
            fwd.close()


def test_datagrams_from_anyone_but_the_forward_target_never_reach_the_vehicle():
    request = Codec(254, 190).encode(ParamRequestRead("FS_PILOT_TIMEOUT", -1, 1, 1))
    with udp_listener() as qgc, sim_link(speed=5.0, udp_out=qgc.getsockname()) as (sim, link):
        ours = link.udp.local_address
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as stranger:
            stranger.bind(("127.0.0.2", 0))  # another address on this host, as another machine would be
            stranger.sendto(request, ours)
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as same_host_other_port:
                same_host_other_port.bind(("127.0.0.1", 0))
                same_host_other_port.sendto(request, ours)
                frames = collect(link, 0.6)
        assert link.forwarded_from_udp == 0
        assert not any(isinstance(f.record, ParamValue) for f in frames)
        qgc.sendto(request, ours)  # the target itself is heard
        frames = collect(link, 1.0, until=lambda f: isinstance(f.record, ParamValue))
        assert link.forwarded_from_udp == 1
        assert any(isinstance(f.record, ParamValue) and f.record.param_id == "FS_PILOT_TIMEOUT" for f in frames)


def _non_loopback_address() -> str | None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect(("192.0.2.1", 9))  # TEST-NET: no packet is sent, the route picks our address
        except OSError:
            return None
        addr = s.getsockname()[0]
    return None if addr.startswith("127.") else addr


def test_a_forward_to_another_machine_warns_that_it_can_command_the_vehicle(tmp_path):
    addr = _non_loopback_address()
    if addr is None:
        pytest.skip("this machine has no non-loopback IPv4 address")
    with udp_listener(addr) as qgc:
        port = qgc.getsockname()[1]
        out = subprocess.run([sys.executable, "-m", "rov_hil.cli.main", "run", "--sim", "--headless", "--no-rrd",
                              "--duration", "1.2", "--udp-out", f"{addr}:{port}", "--tlog", str(tmp_path / "u.tlog")],
                             capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)
        data, _ = qgc.recvfrom(65535)
    assert out.returncode == 0, out.stderr
    warnings = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert len(warnings) == 1
    assert warnings[0].startswith(f"hil run: warning: --udp-out {addr}:{port} is not on this machine")
    assert "--signing-key" in warnings[0]
    assert data[0] == 0xFD  # and it forwards
