"""The two-way .tlog: both directions, readable by pymavlink's own mavlogdump.py, and on
disk as it happens (a killed ground station loses at most a fraction of a second)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import textwrap
import time
from collections import Counter
from pathlib import Path

from rov_hil.link.pty_pair import collect
from rov_hil.link.tlog import TlogReading, read_tlog


def mavlogdump() -> list[str]:
    found = shutil.which("mavlogdump.py") or str(Path(sys.executable).parent / "mavlogdump.py")
    assert Path(found).exists(), "pymavlink's mavlogdump.py not found"
    return [sys.executable, found]


def dump(path: Path) -> list[dict]:
    out = subprocess.run(
        mavlogdump() + ["--format", "json", "--show-source", str(path)], capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    return [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]


def test_the_tlog_holds_both_directions_and_pymavlinks_mavlogdump_reads_it(tmp_path, target):
    path = tmp_path / "flight.tlog"
    with target.link(speed=5.0, tlog=path) as (sim, link):
        assert link.arm().result == 0
        collect(link, 0.4, manual=(800, 0, 500, 0))
        link.param_set("FS_GCS_TIMEOUT", 6.0)
        link.disarm()
        collect(link, 0.1)
    records = dump(path)
    by_source = Counter((r["meta"]["srcSystem"], r["meta"]["type"]) for r in records)
    for t in ("HEARTBEAT", "COMMAND_LONG", "MANUAL_CONTROL", "PARAM_SET"):
        assert by_source[(255, t)] > 0, f"ground station's {t} missing from the log"
    for t in ("HEARTBEAT", "COMMAND_ACK", "ATTITUDE", "SERVO_OUTPUT_RAW", "PARAM_VALUE", "STATUSTEXT"):
        assert by_source[(1, t)] > 0, f"vehicle's {t} missing from the log"
    types = {(r["meta"]["srcSystem"], r["data"]["type"]) for r in records if r["meta"]["type"] == "HEARTBEAT"}
    assert types == {(255, 6), (1, 12)}  # GCS and submarine
    manual = [r["data"] for r in records if r["meta"]["type"] == "MANUAL_CONTROL"]
    assert manual[0]["x"] == 800 and manual[0]["z"] == 500
    # Our reader agrees with pymavlink's, record for record, and finds no damage.
    damage = TlogReading()
    ours = list(read_tlog(path, damage))
    assert damage.clean and len(ours) == len(records)
    stamps = [e.t_wall_usec for e in ours]
    assert stamps == sorted(stamps) and stamps[-1] - stamps[0] > 0.4e6


def test_a_killed_ground_station_loses_at_most_a_fraction_of_a_second_of_log(tmp_path):
    path = tmp_path / "crash.tlog"
    script = textwrap.dedent(f"""
        import os, signal, sys, time
        from rov_hil.link.pty_pair import collect, sim_link
        with sim_link(speed=1.0, tlog={str(path)!r}) as (sim, link):
            collect(link, 1.5)
            print(sim.pid, time.time(), flush=True)
            os.kill(os.getpid(), signal.SIGKILL)
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert out.returncode == -9, out.stderr
    firmware_pid, killed_at = out.stdout.split()
    killed_at = float(killed_at)
    entries = list(read_tlog(path))
    assert len(entries) > 100
    last = entries[-1].t_wall_usec / 1e6
    assert killed_at - last < 0.1  # everything up to the kill is on disk
    # The orphaned firmware follows its parent instead of running on.
    deadline = time.monotonic() + 3.0
    while Path(f"/proc/{firmware_pid}").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not Path(f"/proc/{firmware_pid}").exists()
