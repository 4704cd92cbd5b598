"""--udp-out: a second ground station (another process, pymavlink's own parser) on a UDP
socket sees the submarine, and what it sends reaches the vehicle."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import textwrap

import pytest

from rov_hil.errors import UserError
from rov_hil.link.network import parse_udp_target
from rov_hil.link.pty_pair import collect, sim_link
from rov_hil.telemetry import ParamValue

# A stand-in for QGroundControl / MAVProxy: listens on UDP, parses with pymavlink, and once it
# has heard the vehicle asks it for a parameter through the forward.
LISTENER = textwrap.dedent("""
    import json, socket, sys, time
    from pymavlink.dialects.v20 import common as mavlink2
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    print(sock.getsockname()[1], flush=True)
    sock.settimeout(0.2)
    mav = mavlink2.MAVLink(None, srcSystem=254, srcComponent=190)
    mav.robust_parsing = True
    seen = {"heartbeat_types": [], "param_value": None, "sources": []}
    peer = None
    end = time.monotonic() + float(sys.argv[1])
    while time.monotonic() < end and seen["param_value"] is None:
        try:
            data, peer = sock.recvfrom(65535)
        except socket.timeout:
            continue
        for msg in mav.parse_buffer(data) or []:
            t = msg.get_type()
            if t == "HEARTBEAT":
                seen["heartbeat_types"].append(msg.type)
                seen["sources"].append(msg.get_srcSystem())
                req = mav.param_request_read_encode(1, 1, b"FS_PILOT_TIMEOUT", -1)
                sock.sendto(req.pack(mav), peer)
            elif t == "PARAM_VALUE":
                seen["param_value"] = [msg.param_id, msg.param_value]
    print(json.dumps(seen), flush=True)
""")


def test_a_second_process_on_the_udp_forward_sees_a_submarine_and_can_ask_it_for_parameters():
    listener = subprocess.Popen([sys.executable, "-c", LISTENER, "8"], stdout=subprocess.PIPE, text=True)
    try:
        port = int(listener.stdout.readline())
        with sim_link(speed=2.0, udp_out=("127.0.0.1", port)) as (sim, link):
            # The listener's request reaches the vehicle; its PARAM_VALUE comes back to us
            # and on to the listener.
            collect(link, 6.0, until=lambda f: isinstance(f.record, ParamValue))
            collect(link, 0.2)
            forwarded = link.forwarded_from_udp
        result = json.loads(listener.stdout.readline())
    finally:
        listener.kill()
        listener.wait()
    assert 12 in result["heartbeat_types"]  # MAV_TYPE_SUBMARINE
    assert 6 not in result["heartbeat_types"]  # our own GCS heartbeat is not echoed to it
    assert set(result["sources"]) == {1}
    assert result["param_value"] == ["FS_PILOT_TIMEOUT", 3.0]
    assert forwarded >= 1


def test_nobody_listening_on_the_udp_port_does_not_disturb_the_link():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # a port with nobody on it: sends are refused (ICMP), silently
    with sim_link(speed=5.0, udp_out=("127.0.0.1", port)) as (sim, link):
        collect(link, 0.5)
        assert link.arm().result == 0
        assert link.health().lost == 0


def test_udp_targets_default_to_loopback_and_bad_ones_are_one_line():
    assert parse_udp_target("14550") == ("127.0.0.1", 14550)
    assert parse_udp_target(":14551") == ("127.0.0.1", 14551)
    assert parse_udp_target("192.168.2.1:14550") == ("192.168.2.1", 14550)
    with pytest.raises(UserError, match="HOST:PORT"):
        parse_udp_target("qgc")
    with pytest.raises(UserError, match=r"1\.\.65535"):
        parse_udp_target("127.0.0.1:70000")
