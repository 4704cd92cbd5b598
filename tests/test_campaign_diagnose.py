"""`hil campaign diagnose` on a real Dask cluster: local, or an existing one started with
`dask scheduler` / `dask worker`; a failed flight, --resume, and a worker killed mid-campaign."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

ENV = {**os.environ, "RERUN_ANALYTICS": "0", "PYTHONUNBUFFERED": "1"}
BIN = Path(sys.executable).parent


def campaign(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "rov_hil.cli.main", "campaign", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, env=ENV)


@pytest.fixture(scope="module")
def flights(tmp_path_factory) -> list[Path]:
    """Short flights flown by `hil sim` (20-30 s relay programmes), one a seed."""
    d = tmp_path_factory.mktemp("flights")
    out = []
    procs = []
    for i, (prog, secs) in enumerate((("mixed", 30), ("mixed", 24), ("steps", 30), ("mixed", 26))):
        path = d / f"pool_{i}.tlog"
        procs.append(
            subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "rov_hil.cli.main",
                    "sim",
                    "--programme",
                    prog,
                    "--duration",
                    str(secs),
                    "--seed",
                    str(i + 1),
                    "--out",
                    str(path),
                ],
                env=ENV,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
            )
        )
        out.append(path)
    for p in procs:
        assert p.wait(timeout=300) == 0, p.stderr.read()
    return out


def summary_rows(out: Path) -> list[dict]:
    return pq.read_table(out / "summary.parquet").to_pylist()


def test_every_flight_diagnosed_into_its_folder_a_broken_one_recorded_and_resume_skips_the_done(flights, tmp_path):
    broken = tmp_path / "broken.tlog"
    broken.write_bytes(b"\x00" * 5000)  # no MAVLink in it at all
    out = tmp_path / "camp"
    proc = campaign("diagnose", *flights[:2], broken, "--out", out, "--workers", "2", "--no-rrd")
    assert proc.returncode == 1, proc.stderr  # one flight failed: the exit code says so
    assert "local cluster: 2 worker processes" in proc.stderr
    assert "dashboard:" in proc.stderr
    rows = {r["name"]: r for r in summary_rows(out)}
    assert set(rows) == {"pool_0", "pool_1", "broken"}
    assert rows["broken"]["verdict"] == "error" and "broken.tlog" in proc.stderr
    assert rows["broken"]["error"] and "\n" not in rows["broken"]["error"]
    for name in ("pool_0", "pool_1"):
        r = rows[name]
        assert r["ok"] and r["verdict"] and r["gap_before"] > 0 and r["duration_s"] > 20
        assert (r["date"] is not None and r["vehicle"] == "AMC ROV-IV") or r["vehicle"]
        js = json.loads((out / name / "report.json").read_text())  # the diagnosis's own folder, as hil diagnose
        assert js["effect"] == r["verdict"]
        assert (out / name / "vehicle.toml").exists() and (out / name / "report.md").exists()
    md = (out / "summary.md").read_text()
    assert "[pool_0](pool_0/report.md)" in md and "## Failed" in md and (out / "effects.png").exists()

    # a second run into the same folder without --resume is refused in one line
    again = campaign("diagnose", *flights[:2], broken, "--out", out, "--workers", "1", "--no-rrd")
    assert again.returncode == 2 and "--resume" in again.stderr and len(again.stderr.strip().splitlines()) == 1

    # --resume: the two done flights are skipped, the broken one tried again, the new one run
    stamps = {n: (out / n / "report.json").stat().st_mtime_ns for n in ("pool_0", "pool_1")}
    broken.unlink()
    resumed = campaign("diagnose", *flights[:2], "--out", out, "--workers", "1", "--no-rrd", "--resume")
    assert resumed.returncode == 2 and "different campaign" in resumed.stderr  # other inputs: refused
    broken.write_bytes(b"\x00" * 5000)
    resumed = campaign("diagnose", *flights[:2], broken, "--out", out, "--workers", "1", "--no-rrd", "--resume")
    assert "resuming: 2 of 3 flights already done" in resumed.stderr, resumed.stderr
    assert {n: (out / n / "report.json").stat().st_mtime_ns for n in stamps} == stamps
    assert sorted(r["name"] for r in summary_rows(out)) == ["broken", "pool_0", "pool_1"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_existing_cluster_and_a_worker_killed_mid_campaign(flights, tmp_path):
    """`dask scheduler` and two `dask worker` processes on 127.0.0.1; one worker is killed
    while it diagnoses a flight: its task is rescheduled and every flight is in the summary once."""
    from distributed import Client

    client = None
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [
        subprocess.Popen(
            [str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
            env=ENV,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
    ]
    try:
        for _ in range(2):
            # --no-nanny: a killed worker stays dead (a nanny would restart it)
            procs.append(
                subprocess.Popen(
                    [str(BIN / "dask"), "worker", address, "--nthreads", "1", "--no-nanny", "--no-dashboard"],
                    env=ENV,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                    start_new_session=True,
                )
            )
        client = Client(address, timeout=60)
        client.wait_for_workers(2, timeout=60)
        pids = client.run(os.getpid)  # worker address -> its process
        out = tmp_path / "camp"
        run = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "rov_hil.cli.main",
                "campaign",
                "diagnose",
                *map(str, flights),
                "--out",
                str(out),
                "--scheduler",
                address,
                "--no-rrd",
            ],
            env=ENV,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        victim = None
        deadline = time.monotonic() + 120
        while victim is None and time.monotonic() < deadline and run.poll() is None:
            busy = {w: keys for w, keys in client.processing().items() if keys}
            if busy:
                addr = sorted(busy)[0]
                victim = pids[addr]
                break
            time.sleep(0.2)
        assert victim is not None, "no task started on the cluster"
        time.sleep(1.0)  # well inside a diagnosis (several seconds each)
        os.kill(victim, signal.SIGKILL)
        stdout, stderr = run.communicate(timeout=600)
        assert run.returncode == 0, stderr
        assert f"scheduler {address}: 2 workers" in stderr
        rows = summary_rows(out)
        assert sorted(r["name"] for r in rows) == sorted(f.stem for f in flights)  # each once
        assert all(r["ok"] for r in rows), [r["error"] for r in rows]
        # the killed worker's flight was diagnosed again by the one left
        assert not any(r["worker"].endswith(f":{victim}") for r in rows)
        assert "4 flights: 4 diagnosed, 0 failed" in stdout
    finally:
        if client is not None:
            client.close()
        for p in reversed(procs):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
