"""Connect MAVProxy to the emulated firmware and say what it complained about.

    python tools/mavproxy_check.py /path/to/venv/bin/mavproxy.py [--seconds 20]

MAVProxy is not a test dependency (with its OpenCV and VTK it is over a gigabyte), so this
check is run by hand where it is installed (`python -m venv /tmp/mp && /tmp/mp/bin/pip install
MAVProxy`). It starts the emulated firmware on a pty pair, runs MAVProxy headless on the other
end for a while, and fails (exit 1) if MAVProxy reported a fence breach, a refused command,
or did not get every parameter.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("mavproxy", help="path of mavproxy.py")
    p.add_argument("--seconds", type=float, default=20.0, help="how long MAVProxy stays connected")
    args = p.parse_args(argv)

    from rov_hil.link.pty_pair import SimVehicle

    with SimVehicle(speed=1.0) as sim, tempfile.TemporaryDirectory(prefix="mavproxy-") as cwd:
        try:
            proc = subprocess.run([args.mavproxy, f"--master={sim.path}", "--baudrate", str(sim.baud),
                                   "--non-interactive", "--daemon"], cwd=cwd, capture_output=True, text=True,
                                  timeout=args.seconds)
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


if __name__ == "__main__":
    sys.exit(main())
