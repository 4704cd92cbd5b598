"""MAVProxy, a ground station nobody here wrote, connected to each firmware over a pty.

It must get every parameter, see no fence breach and have nothing refused, on the emulated
firmware and on the compiled board image alike (tools/mavproxy_check.py does the watching)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

TOOL = Path(__file__).resolve().parents[1] / "tools" / "mavproxy_check.py"


def test_mavproxy_gets_every_parameter_and_is_refused_nothing(target, mavproxy):
    proc = subprocess.run([sys.executable, str(TOOL), mavproxy, "--target", target.kind, "--seconds", "25"],
                          capture_output=True, text=True, timeout=180, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    last = proc.stdout.strip().splitlines()[-1]
    assert last.startswith("OK: Received ") and "no fence breach, nothing refused" in last
