"""Connect MAVProxy to the emulated firmware and say what it complained about.

    python tools/mavproxy_check.py /path/to/venv/bin/mavproxy.py [--seconds 20]
    python tools/mavproxy_check.py /path/to/venv/bin/mavproxy.py --forward
    python tools/mavproxy_check.py /path/to/venv/bin/mavproxy.py --param-load tuned.params
    python tools/mavproxy_check.py /path/to/venv/bin/mavproxy.py --target board

The test suite runs it with MAVProxy from PyPI installed without its map and plotting extras
(tests/conftest.py's `mavproxy` fixture); by hand, `python -m venv /tmp/mp && /tmp/mp/bin/pip
install MAVProxy` gives the full one. It starts the vehicle on a pty pair (--target: the
emulated firmware, or the compiled board image on simboard), runs MAVProxy headless on the
other end for a while, and fails (exit 1) if MAVProxy reported a fence breach, a refused
command, or did not get every parameter.

--forward: MAVProxy also serves the vehicle on TCP (--out tcpin:) and UDP (--out udpin:), as
it does for a field ROV's tether, and `hil run --connect` flies a script through each
(tcp:HOST:PORT, then udpout:HOST:PORT); it fails if either run fails or the relays never
switched. tests/test_link_network.py runs this when MAVPROXY names mavproxy.py.

With --param-load FILE it drives MAVProxy's own console (on a pseudo-terminal, as a user
types): once the parameters are in, `param load FILE`, then `param show` of each name; it
fails unless MAVProxy loaded every line, refused none, and shows the values the file holds
(what `hil tune` writes must load as it is).
"""

from __future__ import annotations

import argparse
import re
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("mavproxy", help="path of mavproxy.py")
    p.add_argument("--seconds", type=float, default=20.0, help="how long MAVProxy stays connected")
    p.add_argument("--forward", action="store_true",
                   help="fly hil run --connect through MAVProxy's TCP and UDP outputs instead")
    p.add_argument("--param-load", default=None, metavar="FILE",
                   help="load this parameter file with MAVProxy's `param load` and check every value")
    p.add_argument("--target", choices=("firmware_sim", "board"), default="firmware_sim",
                   help="the emulated firmware (default) or the compiled firmware on the emulated board")
    args = p.parse_args(argv)
    if args.param_load is not None:
        return param_load(args.mavproxy, args.param_load, target=args.target, timeout_s=max(args.seconds, 40.0))

    with _vehicle(args.target) as sim, tempfile.TemporaryDirectory(prefix="mavproxy-") as cwd:
        command = [args.mavproxy, f"--master={sim.path}", "--baudrate", str(sim.baud), "--non-interactive",
                   "--daemon"]
        if args.forward:
            return forward(command, Path(cwd))
        try:
            proc = subprocess.run(command, cwd=cwd, capture_output=True, text=True, timeout=args.seconds)
            out = proc.stdout + proc.stderr
        except subprocess.TimeoutExpired as exc:  # the normal end: MAVProxy runs until stopped
            out = (exc.stdout or b"").decode(errors="replace") + (exc.stderr or b"").decode(errors="replace")
    problems = []
    if "fence breach" in out:
        problems.append("MAVProxy reported a fence breach")
    refused = re.findall(r"(?im)^.*(not supported|unsupported|denied).*$", out)
    problems += [f"refused: {line.strip()}" for line in refused]
    got = re.search(r"Received (\d+) parameters", out)
    if got is None:
        problems.append("MAVProxy did not receive the parameters")
    print(out.strip())
    print("---")
    print("; ".join(problems) if problems else f"OK: {got.group(0)}, no fence breach, nothing refused")
    return 1 if problems else 0


def _vehicle(target: str):
    """The vehicle on its pty: a context manager with .path and .baud, both firmwares in real time."""
    if target == "board":
        from rov_hil.simboard.board import SimBoard

        return SimBoard(speed=1.0)
    from rov_hil.link.pty_pair import SimVehicle

    return SimVehicle(speed=1.0)


def _free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _serving(port: int, timeout_s: float) -> bool:
    """Whether a TCP server takes connections on port within timeout_s (MAVProxy starts slowly)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1.0).close()
            return True
        except OSError:
            time.sleep(0.2)
    return False


def forward(command: list[str], cwd: Path) -> int:
    """MAVProxy serving TCP and UDP; hil run --connect flies a script through each."""
    from rov_hil.link.flightlog import read_flight

    tcp, udp = _free_port(socket.SOCK_STREAM), _free_port(socket.SOCK_DGRAM)
    proxy = subprocess.Popen(command + [f"--out=tcpin:127.0.0.1:{tcp}", f"--out=udpin:127.0.0.1:{udp}"], cwd=cwd,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, text=True)
    problems, done = [], []
    try:
        if not _serving(tcp, 30.0):
            problems.append(f"MAVProxy never served TCP {tcp}")
        for url, script in ((f"tcp:127.0.0.1:{tcp}", "turn"), (f"udpout:127.0.0.1:{udp}", "dive")):
            tlog = cwd / f"{script}.tlog"
            run = subprocess.run([sys.executable, "-m", "rov_hil.cli.main", "run", "--connect", url, "--script",
                                  script, "--tlog", str(tlog), "--no-rrd", "--connect-timeout", "15"],
                                 capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
            print(run.stdout.strip())
            if run.returncode != 0:
                problems.append(f"hil run --connect {url} failed: {run.stderr.strip()}")
                continue
            flight = read_flight(tlog)
            if not (flight.servo.values != 0).any():
                problems.append(f"hil run --connect {url}: the relays never switched")
                continue
            done.append(f"{script} flown over {url}")
    finally:
        proxy.terminate()
        try:
            out, _ = proxy.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proxy.kill()
            out, _ = proxy.communicate()
    print(out.strip())
    print("---")
    print("; ".join(problems) if problems else f"OK: {', '.join(done)} through MAVProxy")
    return 1 if problems else 0


def param_load(mavproxy: str, path: str, *, target: str = "firmware_sim", timeout_s: float = 40.0) -> int:
    """`param load PATH` typed into MAVProxy's console, connected to the vehicle."""
    import os
    import select
    import time

    from rov_hil.firmware_sim.params import float32
    from rov_hil.tune.paramfile import format_value, read_params

    wanted = read_params(path)
    path = os.path.abspath(path)
    with _vehicle(target) as sim, tempfile.TemporaryDirectory(prefix="mavproxy-") as cwd:
        master, slave = os.openpty()
        proc = subprocess.Popen([mavproxy, f"--master={sim.path}", "--baudrate", str(sim.baud)], stdin=slave,
                                stdout=slave, stderr=slave, cwd=cwd, start_new_session=True)
        os.close(slave)
        seen = bytearray()

        def read_until(pattern: str, seconds: float) -> bool:
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                if re.search(pattern.encode(), seen):
                    return True
                ready, _, _ = select.select([master], [], [], 0.1)
                if ready:
                    try:
                        seen.extend(os.read(master, 65536))
                    except OSError:
                        return False
            return bool(re.search(pattern.encode(), seen))

        try:
            got_params = read_until(r"Received \d+ parameters", timeout_s)
            os.write(master, f"param load {path}\r".encode())
            loaded = read_until(r"Loaded \d+ parameters from", 10.0)
            for name in wanted:
                os.write(master, f"param show {name}\r".encode())
                read_until(rf"\n{name}\s+\S+", 5.0)
        finally:
            proc.kill()
            proc.wait(10)
            os.close(master)
    out = seen.decode(errors="replace").replace("\r", "")
    problems = []
    if not got_params:
        problems.append("MAVProxy did not receive the parameters")
    if not loaded:
        problems.append("MAVProxy did not say it loaded the file")
    problems += [f"MAVProxy: {m.group(0).strip()}" for m in re.finditer(r"(?m)^.*(Invalid line|Unknown parameter).*$",
                                                                       out)]
    for name, value in wanted.items():
        shown = re.findall(rf"(?m)^(?:\S*> )?{name}\s+(\S+)\s*$", out)
        if not shown or float32(float(shown[-1])) != float32(value):
            problems.append(f"{name}: MAVProxy shows {shown[-1] if shown else 'nothing'}, the file says "
                            f"{format_value(value)}")
    print(out.strip())
    print("---")
    print("; ".join(problems) if problems else f"OK: MAVProxy loaded all {len(wanted)} parameters of {path}")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
