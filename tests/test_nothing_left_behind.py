"""Every writer puts its file in place whole or not at all, and replaces only a regular file.

The mechanism (rov_hil.files) and each writer that goes through it: a simulated flight, the
.tlog of a run (begun when the vehicle answers), a replay's .rrd, a diagnosis report folder,
a campaign that fails before its first result. Real files, a real FIFO, real failures.
"""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from cli_harness import snapshot
from hypothesis import given, settings
from hypothesis import strategies as st

from rov_hil.errors import UserError
from rov_hil.files import StagedFile, staged_folder, what_is, write_atomic


class Boom(Exception):
    pass


def test_a_write_that_fails_leaves_the_old_file_whole_and_no_temporary_file(tmp_path):
    target = tmp_path / "report.json"
    target.write_text("the earlier report\n")
    with pytest.raises(Boom), StagedFile(target) as tmp:
        tmp.write_text("half a new rep")
        raise Boom
    assert target.read_text() == "the earlier report\n"
    assert sorted(os.listdir(tmp_path)) == ["report.json"]


@settings(max_examples=25, deadline=None)
@given(data=st.one_of(st.binary(max_size=5000), st.text(max_size=2000)))
def test_write_atomic_writes_exactly_what_it_is_given(tmp_path_factory, data):
    target = tmp_path_factory.mktemp("atomic") / "out.bin"
    write_atomic(target, data)
    assert target.read_bytes() == (data.encode() if isinstance(data, str) else data)
    assert os.listdir(target.parent) == ["out.bin"]


def test_a_replaced_file_keeps_its_mode_a_new_one_gets_the_umask_and_mode_overrides(tmp_path):
    shared = tmp_path / "vehicle.toml"
    shared.write_text("old\n")
    shared.chmod(0o664)
    write_atomic(shared, "new\n")
    assert stat.S_IMODE(shared.stat().st_mode) == 0o664 and shared.read_text() == "new\n"
    fresh = tmp_path / "plot.png"
    write_atomic(fresh, b"png")
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(fresh.stat().st_mode) == 0o666 & ~umask
    key = tmp_path / "rov.key"
    write_atomic(key, "secret\n", mode=0o600)
    assert stat.S_IMODE(key.stat().st_mode) == 0o600


def test_only_a_regular_file_is_ever_replaced(tmp_path):
    fifo = tmp_path / "out.json"
    os.mkfifo(fifo)
    with pytest.raises(UserError, match="is a FIFO, not a regular file"):
        write_atomic(fifo, "{}")
    assert what_is(fifo) == "a FIFO"
    (tmp_path / "folder").mkdir()
    with pytest.raises(UserError, match="is a directory"):
        write_atomic(tmp_path / "folder", "{}")
    if os.geteuid() == 0:
        device = tmp_path / "full"
        os.mknod(device, stat.S_IFCHR | 0o600, os.makedev(1, 7))
        with pytest.raises(UserError, match="is a character device"):
            write_atomic(device, "key")
        assert stat.S_ISCHR(os.lstat(device).st_mode)
    assert sorted(os.listdir(tmp_path)) == sorted(["out.json", "folder", *(["full"] if os.geteuid() == 0 else [])])


def test_a_symbolic_link_is_followed_and_stays(tmp_path):
    real = tmp_path / "flights" / "x.json"
    real.parent.mkdir()
    real.write_text("old")
    link = tmp_path / "latest.json"
    link.symlink_to(real)
    write_atomic(link, "new")
    assert link.is_symlink() and real.read_text() == "new"


def test_a_staged_folder_appears_whole_or_leaves_its_destination_as_it_was(tmp_path):
    out = tmp_path / "flight-diagnosis"
    with pytest.raises(Boom), staged_folder(out) as tmp:
        (tmp / "vehicle.toml").write_text("written first")
        raise Boom
    assert os.listdir(tmp_path) == []
    with staged_folder(out) as tmp:
        (tmp / "report.md").write_text("one")
    assert (out / "report.md").read_text() == "one"
    (out / "notes.txt").write_text("the user's")
    with staged_folder(out) as tmp:
        (tmp / "report.md").write_text("two")
        (tmp / "plots").mkdir()
        (tmp / "plots" / "a.png").write_bytes(b"png")
    assert (out / "report.md").read_text() == "two" and (out / "notes.txt").read_text() == "the user's"
    assert (out / "plots" / "a.png").exists() and sorted(os.listdir(tmp_path)) == ["flight-diagnosis"]


def test_a_simulated_flight_that_fails_leaves_no_file_and_the_old_one_whole(tmp_path):
    from rov_hil.model import load_vehicle
    from rov_hil.model.programmes import programme
    from rov_hil.sim.simflight import fly

    out = tmp_path / "f.tlog"
    out.write_bytes(b"an earlier flight")

    def levels(t: float):
        if t > 0.5:
            raise Boom
        return programme("turn").levels_at(t)

    with pytest.raises(Boom):
        fly(load_vehicle(), levels, 2.0, out, seed=0)
    assert out.read_bytes() == b"an earlier flight" and os.listdir(tmp_path) == ["f.tlog"]


def test_a_held_tlog_leaves_no_file_until_it_begins_then_replaces_the_old_one_whole(tmp_path):
    from rov_hil.link.frame_codec import Codec
    from rov_hil.link.tlog import TlogWriter, read_tlog
    from rov_hil.telemetry import Heartbeat

    path = tmp_path / "logs" / "run.tlog"
    never = TlogWriter(path, held=True)
    never.write(b"\xfd" + bytes(20))
    never.close()
    assert not path.parent.exists()  # the default logs/ folder is made by the first record only
    path.parent.mkdir()
    path.write_bytes(b"the flight before")
    flown = TlogWriter(path, held=True, replace=True)
    raw = Codec(1, 1).encode(Heartbeat(type=12, autopilot=0, base_mode=0, custom_mode=0, system_status=4))
    flown.write(raw)
    assert path.read_bytes() == b"the flight before"
    flown.begin()
    flown.write(raw)
    flown.close()
    assert len(list(read_tlog(path))) == 2 and sorted(os.listdir(path.parent)) == ["run.tlog"]


def test_a_held_tlog_begins_by_itself_past_its_bound_so_memory_stays_bounded(tmp_path):
    from rov_hil.link.tlog import TlogWriter

    path = tmp_path / "busy.tlog"
    tlog = TlogWriter(path, held=True)
    tlog.HELD_MAX_BYTES = 1000
    for _ in range(10):
        tlog.write(bytes(60))
    assert not path.exists()
    for _ in range(10):
        tlog.write(bytes(60))
    assert tlog.begun and path.stat().st_size > 1000
    tlog.close()


def test_a_run_refused_before_the_vehicle_answers_leaves_no_tlog_and_keeps_the_old_one(tmp_path):
    from rov_hil.link.pty_pair import PtyPair

    old = tmp_path / "kept.tlog"
    old.write_bytes(b"an earlier flight")
    with PtyPair() as pty:
        for argv in (["--tlog", str(tmp_path / "new.tlog")], ["--tlog", str(old), "--force"], []):
            proc = subprocess.run([sys.executable, "-m", "rov_hil.cli.main", "run", "--port", pty.path, "--headless",
                                   "--connect-timeout", "1", *argv], capture_output=True, text=True, timeout=60,
                                  cwd=tmp_path, stdin=subprocess.DEVNULL)
            assert proc.returncode == 2 and "no heartbeat" in proc.stderr
    assert sorted(os.listdir(tmp_path)) == ["kept.tlog"] and old.read_bytes() == b"an earlier flight"


def test_a_replay_that_cannot_finish_leaves_no_rrd(tmp_path, monkeypatch):
    from rov_hil.console import replay
    from rov_hil.model import load_vehicle
    from rov_hil.model.programmes import programme
    from rov_hil.sim.simflight import fly_programme

    tlog = tmp_path / "f.tlog"
    fly_programme(load_vehicle(), programme("turn"), 2.0, tlog)

    def broken(*args, **kw):
        raise Boom

    monkeypatch.setattr(replay, "read_tlog", broken)
    with pytest.raises(Boom):
        replay.tlog_to_rrd(tlog, tmp_path / "f.rrd")
    assert os.listdir(tmp_path) == ["f.tlog"]


def test_a_campaign_whose_cluster_does_not_answer_leaves_no_folder(tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text('[sweep]\nmanoeuvre = "survey"\nsamples = 2\nduration_s = 10\n\n[vary]\n'
                    '"current.east_m_s" = { min = -0.1, max = 0.1 }\n')
    before = snapshot(tmp_path)
    proc = subprocess.run([sys.executable, "-m", "rov_hil.cli.main", "campaign", "sweep", str(spec), "--out",
                           str(tmp_path / "sweep"), "--scheduler", "tcp://127.0.0.1:9"], capture_output=True, text=True,
                          timeout=120, cwd=tmp_path)
    assert proc.returncode == 2 and "no Dask scheduler answers" in proc.stderr, proc.stderr
    assert snapshot(tmp_path) == before


def test_campaign_folders_holding_earlier_results_need_force_or_resume(tmp_path):
    """An --out with a summary.md of an earlier sweep is refused; --force starts anew there."""
    spec = tmp_path / "spec.toml"
    spec.write_text('[sweep]\nmanoeuvre = "survey"\nsamples = 2\nvehicles_per_task = 2\nduration_s = 10\n\n[vary]\n'
                    '"current.east_m_s" = { min = -0.1, max = 0.1 }\n')
    out = tmp_path / "sweep"
    out.mkdir()
    (out / "summary.md").write_text("an earlier summary\n")
    (out / "mine.txt").write_text("the user's\n")

    def sweep(*extra):
        return subprocess.run([sys.executable, "-m", "rov_hil.cli.main", "campaign", "sweep", str(spec), "--out",
                               str(out), "--workers", "1", *extra], capture_output=True, text=True, timeout=600,
                              cwd=tmp_path)

    refused = sweep()
    assert refused.returncode == 2 and "already holds an earlier campaign (summary.md)" in refused.stderr
    assert sorted(os.listdir(out)) == ["mine.txt", "summary.md"]
    forced = sweep("--force")
    assert forced.returncode == 0, forced.stderr
    assert (out / "summary.md").read_text() != "an earlier summary\n" and (out / "mine.txt").exists()
    resumed = sweep("--resume")
    assert resumed.returncode == 0 and "resuming: 1 of 1 tasks already done" in resumed.stderr


@pytest.fixture(autouse=True)
def _here(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return Path(tmp_path)


def test_a_read_only_file_system_is_called_that(tmp_path):
    """An output on a read-only mount, new or replaced with --force, is refused as such (not as
    "permission denied", which sends a user to chmod)."""
    from cli_harness import refused_in

    ro = tmp_path / "ro"
    ro.mkdir()
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(ro)]).returncode:
        pytest.skip("needs to mount a tmpfs (root)")
    try:
        (ro / "v.toml").write_text("an earlier file\n")
        assert subprocess.run(["mount", "-o", "remount,ro", str(ro)]).returncode == 0
        refused_in(tmp_path, ["keygen", str(ro / "rov.key")], ["read-only file system"])
        refused_in(tmp_path, ["vehicle", "init", str(ro / "v.toml"), "--force"], ["read-only file system"])
    finally:
        subprocess.run(["umount", str(ro)])
