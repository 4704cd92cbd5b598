"""Network links: MAVLink over UDP and TCP, the way field ROVs reach the surface (an
Ethernet tether, often through mavlink-router or MAVProxy), and the UDP forward of
`hil run --udp-out`. Sockets only: no MAVLink here (frames are rov_hil.link.frame_codec's).

`hil run --connect URL` takes the words of MAVProxy and mavlink-router:

    udpin:HOST:PORT    listen on HOST:PORT and talk to the first sender heard (the
                       vehicle, or a router that sends to this machine)
    udpout:HOST:PORT   send to HOST:PORT (a router's or MAVProxy's UDP server) and hear
                       what comes back from there
    tcp:HOST:PORT      connect to a TCP server (MAVProxy's tcpin, mavlink-router's 5760)

The ports have the serial port's interface (fileno, read, write, close, rx_bytes,
tx_bytes, path), so VehicleLink runs over them unchanged: the same console, .tlog and
recording. A TCP connection that drops raises PortLost like an unplugged cable, and the
link opens it again when the server is back; UDP has no connection to lose.
"""

from __future__ import annotations

import errno
import ipaddress
import select
import socket
import time
from dataclasses import dataclass

from rov_hil.errors import UserError
from rov_hil.link.serial_port import PortLost

KINDS = ("udpin", "udpout", "tcp")
CONNECT_HELP = "udpin:HOST:PORT, udpout:HOST:PORT or tcp:HOST:PORT (e.g. udpin:0.0.0.0:14550, tcp:127.0.0.1:5760)"
TCP_CONNECT_TIMEOUT_S = 3.0
WRITE_TIMEOUT_S = 2.0  # a TCP peer that takes nothing for this long is gone, as a serial write timeout


@dataclass(frozen=True)
class Endpoint:
    """Where a network link goes: its kind (KINDS), host and port."""

    kind: str
    host: str
    port: int

    @property
    def url(self) -> str:
        return f"{self.kind}:{self.host}:{self.port}"


def parse_endpoint(text: str) -> Endpoint:
    """udpin:HOST:PORT, udpout:HOST:PORT or tcp:HOST:PORT -> Endpoint (a one-line UserError
    for anything else)."""
    kind, _, rest = text.strip().partition(":")
    host, sep, port_s = rest.rpartition(":")
    if kind not in KINDS or not sep or not host:
        raise UserError(f"--connect wants {CONNECT_HELP}, got {text!r}")
    try:
        port = int(port_s)
    except ValueError:
        raise UserError(f"--connect {text}: the port must be a number, got {port_s!r}") from None
    if not 0 < port < 65536:
        raise UserError(f"--connect {text}: the port must be 1..65535, got {port}")
    return Endpoint(kind, host.strip("[]"), port)


def _address(ep: Endpoint) -> tuple[str, int]:
    try:
        return socket.getaddrinfo(ep.host, ep.port, socket.AF_INET, socket.SOCK_DGRAM)[0][4]
    except socket.gaierror as exc:
        raise UserError(f"{ep.url}: cannot resolve host {ep.host!r}: {exc.strerror}") from None


def _bind_error(ep: Endpoint, exc: OSError) -> UserError:
    if exc.errno == errno.EADDRINUSE:
        return UserError(f"{ep.url}: UDP port {ep.port} is in use (MAVProxy, QGroundControl or another hil run "
                         "listening there?)")
    if exc.errno == errno.EADDRNOTAVAIL:
        return UserError(f"{ep.url}: {ep.host} is not an address of this machine (0.0.0.0 listens on all)")
    if exc.errno == errno.EACCES:
        return UserError(f"{ep.url}: permission denied (ports below 1024 need root)")
    return UserError(f"{ep.url}: cannot listen there: {exc.strerror or exc}")


class _SocketPort:
    """What the network ports share: the socket, the byte counts, closing."""

    def __init__(self, ep: Endpoint, sock: socket.socket) -> None:
        self.endpoint = ep
        self.path = ep.url
        self._sock = sock
        self.rx_bytes = 0
        self.tx_bytes = 0
        self.send_errors = 0

    def fileno(self) -> int:
        return self._sock.fileno()

    def close(self) -> None:
        self._sock.close()


class _UdpPort(_SocketPort):
    """What the UDP ports share: reading every datagram waiting, never blocking."""

    def __init__(self, ep: Endpoint, sock: socket.socket) -> None:
        sock.setblocking(False)
        super().__init__(ep, sock)
        self.refused = 0  # ICMP port unreachable: nothing listens where we sent

    def _receive(self) -> bytes:
        raise NotImplementedError

    def read(self, max_bytes: int = 65536) -> bytes:
        chunks, size = [], 0
        while size < max_bytes:
            try:
                data = self._receive()
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionRefusedError:  # from an earlier send: not the link's end
                self.refused += 1
                break
            except OSError:
                self.send_errors += 1
                break
            chunks.append(data)
            size += len(data)
        self.rx_bytes += size
        return b"".join(chunks)


class UdpInPort(_UdpPort):
    """udpin: a UDP socket bound to HOST:PORT, talking to one peer: the first sender heard.
    What is written goes to it (nothing is sent before anyone is heard). Datagrams from
    anyone else are dropped while the peer keeps sending; one silent for PEER_HOLD_S is
    replaced by the next sender (the vehicle came back on another address, or a router
    restarted). So a second sender on the port cannot take the link over, nor be mixed in."""

    PEER_HOLD_S = 2.0

    def __init__(self, ep: Endpoint) -> None:
        address = _address(ep)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind(address)
        except OSError as exc:
            sock.close()
            raise _bind_error(ep, exc) from None
        super().__init__(ep, sock)
        self.loopback = ipaddress.ip_address(address[0]).is_loopback
        self.peer: tuple[str, int] | None = None
        self._peer_heard_at = 0.0
        self.unsent = 0  # frames written before anyone was heard
        self.ignored = 0  # datagrams from others while the peer was live

    @property
    def warning(self) -> str | None:
        """One line for the user when the port can be reached from the network, else None."""
        if self.loopback:
            return None
        return (f"warning: {self.path} takes the vehicle from the first machine that sends there; "
                "set --signing-key so that no one else can pose as it")

    def _receive(self) -> bytes:
        while True:
            data, sender = self._sock.recvfrom(65535)
            now = time.monotonic()
            if sender != self.peer and self.peer is not None and now - self._peer_heard_at < self.PEER_HOLD_S:
                self.ignored += 1
                continue
            self.peer, self._peer_heard_at = sender, now
            return data

    def write(self, data: bytes) -> None:
        if self.peer is None:
            self.unsent += 1
            return
        try:
            self._sock.sendto(data, self.peer)
            self.tx_bytes += len(data)
        except OSError:  # network down, buffer full: UDP is best effort
            self.send_errors += 1

    def silence_hint(self) -> str:
        return (f"nothing arrived on UDP {self.endpoint.host}:{self.endpoint.port}: is the vehicle or its router "
                "sending to this machine and port?")


class UdpOutPort(_UdpPort):
    """udpout: a UDP socket connected to HOST:PORT: writes go there, and only datagrams from
    there are read (the kernel drops the rest)."""

    def __init__(self, ep: Endpoint) -> None:
        address = _address(ep)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.connect(address)
        except OSError as exc:
            sock.close()
            raise UserError(f"{ep.url}: cannot reach {address[0]}:{ep.port}: {exc.strerror or exc}") from None
        super().__init__(ep, sock)

    def _receive(self) -> bytes:
        return self._sock.recv(65535)

    def write(self, data: bytes) -> None:
        try:
            self._sock.send(data)
            self.tx_bytes += len(data)
        except ConnectionRefusedError:
            self.refused += 1
        except OSError:
            self.send_errors += 1

    def silence_hint(self) -> str:
        ep = self.endpoint
        if self.refused:
            return f"nothing listens on UDP {ep.host}:{ep.port} (refused): start the router or MAVProxy's udpin there"
        return f"nothing came back from UDP {ep.host}:{ep.port}: is a router or MAVProxy serving MAVLink there?"


class TcpPort(_SocketPort):
    """tcp: a TCP connection to a MAVLink server. The server closing it, or a write that
    waits WRITE_TIMEOUT_S, raises PortLost."""

    def __init__(self, ep: Endpoint) -> None:
        try:
            sock = socket.create_connection((ep.host, ep.port), timeout=TCP_CONNECT_TIMEOUT_S)
        except socket.gaierror as exc:
            raise UserError(f"{ep.url}: cannot resolve host {ep.host!r}: {exc.strerror}") from None
        except ConnectionRefusedError:
            raise UserError(f"{ep.url}: connection refused: nothing listens on TCP {ep.host}:{ep.port} "
                            "(start MAVProxy's tcpin or mavlink-router there)") from None
        except TimeoutError:
            raise UserError(f"{ep.url}: no answer within {TCP_CONNECT_TIMEOUT_S:g} s "
                            "(host down, or a firewall?)") from None
        except OSError as exc:
            raise UserError(f"{ep.url}: cannot connect: {exc.strerror or exc}") from None
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)  # frames go out as written
        sock.setblocking(False)
        super().__init__(ep, sock)

    def read(self, max_bytes: int = 65536) -> bytes:
        try:
            data = self._sock.recv(max_bytes)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError as exc:
            raise PortLost(f"lost the TCP connection {self.path}: {exc.strerror or exc}") from None
        if not data:
            raise PortLost(f"lost the TCP connection {self.path}: the server closed it")
        self.rx_bytes += len(data)
        return data

    def write(self, data: bytes) -> None:
        view = memoryview(data)
        deadline = time.monotonic() + WRITE_TIMEOUT_S
        while view:
            try:
                view = view[self._sock.send(view):]
                continue
            except (BlockingIOError, InterruptedError):
                pass
            except OSError as exc:
                raise PortLost(f"lost the TCP connection {self.path} while writing: {exc.strerror or exc}") from None
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([], [self._sock], [], left)[1]:
                raise PortLost(f"writing to {self.path} timed out (the server takes nothing)")
        self.tx_bytes += len(data)

    def silence_hint(self) -> str:
        return "connected, but nothing came: is the server connected to the vehicle?"


def open_endpoint(ep: Endpoint) -> UdpInPort | UdpOutPort | TcpPort:
    """The port for an endpoint; a one-line UserError when it cannot be opened."""
    return {"udpin": UdpInPort, "udpout": UdpOutPort, "tcp": TcpPort}[ep.kind](ep)


# --- the UDP forward of hil run --udp-out ----------------------------------------------------


def parse_udp_target(text: str) -> tuple[str, int]:
    """HOST:PORT, :PORT or PORT (loopback when the host is left out) -> (host, port)."""
    t = text.strip()
    host, sep, port_s = t.rpartition(":")
    if not sep:
        host, port_s = "", t
    host = host.strip("[]") or "127.0.0.1"
    try:
        port = int(port_s)
    except ValueError:
        raise UserError(f"--udp-out wants HOST:PORT (e.g. 127.0.0.1:14550), got {text!r}") from None
    if not 0 < port < 65536:
        raise UserError(f"--udp-out port must be 1..65535, got {port}")
    return host, port


class UdpForward:
    """A UDP peer for QGroundControl or MAVProxy, as MAVProxy's --out: what the vehicle sends
    goes out as one datagram per frame; datagrams that come back (the other ground station's
    commands) are handed to the caller to pass on to the vehicle.

    What comes back can drive the vehicle, so the socket is exposed as little as it can be:
    it is connected to the target (the kernel then delivers datagrams from that address and
    port only), and bound to loopback when the target is on this machine. A target on the
    network is what tells it otherwise: the socket then sits on the one interface that
    routes there, and `warning` says so (callers print it).
    """

    def __init__(self, host: str, port: int) -> None:
        try:
            infos = socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)
        except socket.gaierror as exc:
            raise UserError(f"--udp-out: cannot resolve host {host!r}: {exc.strerror}") from None
        self.address = infos[0][4]
        self.loopback = ipaddress.ip_address(self.address[0]).is_loopback
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            if self.loopback:
                self._sock.bind(("127.0.0.1", 0))
            self._sock.connect(self.address)
        except OSError as exc:
            self._sock.close()
            raise UserError(f"--udp-out: cannot reach {self.address[0]}:{port}: {exc.strerror or exc}") from None
        self._sock.setblocking(False)
        self.local_address = self._sock.getsockname()
        self.sent = 0
        self.received = 0
        self.send_errors = 0

    @property
    def warning(self) -> str | None:
        """One line for the user when the forward is reachable from the network, else None."""
        if self.loopback:
            return None
        host, port = self.address
        return (f"warning: --udp-out {host}:{port} is not on this machine: UDP port {self.local_address[1]} on "
                f"{self.local_address[0]} takes commands for the vehicle from {host}:{port}; "
                "set --signing-key so that no one else can command it")

    def fileno(self) -> int:
        return self._sock.fileno()

    def send(self, raw: bytes) -> None:
        try:
            self._sock.send(raw)
            self.sent += 1
        except OSError:  # nobody listening yet, network down: forwarding is best effort
            self.send_errors += 1

    def receive(self) -> list[bytes]:
        """Datagrams waiting on the socket (never blocks)."""
        out = []
        while True:
            try:
                data = self._sock.recv(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                # ECONNREFUSED from an earlier send to a closed port: not fatal.
                self.send_errors += 1
                break
            self.received += 1
            out.append(data)
        return out

    def close(self) -> None:
        self._sock.close()
