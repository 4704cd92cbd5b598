"""What the README promises of the commands, checked as a user would run them:
an editable vehicle file, the packaged one never edited, record counts that are true, a
script run with its .rrd and the survey of the README, a signed link that says so, the
status line's round trip filled in, and one set of words for relay switching."""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from rov_hil.cli.main import main
from rov_hil.model import load_vehicle
from rov_hil.model.vehicle import default_vehicle_path

HIL = Path(sys.executable).with_name("hil")
ENV = {**os.environ, "RERUN_ANALYTICS": "0"}
BENCH = "voltage_V,thrust_N\n" + "".join(f"{v},{0.373 * max(v - 2, 0):.4f}\n" for v in range(3, 13))


def test_vehicle_init_writes_an_editable_copy_with_its_comments(tmp_path, capsys):
    mine = tmp_path / "my_rov.toml"
    assert main(["vehicle", "init", str(mine)]) == 0
    text = mine.read_text()
    packaged = default_vehicle_path().read_text()
    assert "# paper, Table 1" in text and text.count("#") >= packaged.count("#")  # every comment kept
    assert tomllib.loads(text)["vehicle"]["name"] == "my_rov"
    v = load_vehicle(mine)
    assert v.mass_kg == load_vehicle().mass_kg
    assert main(["vehicle", "init", str(mine)]) == 2  # never replaced without --force
    assert "already exists" in capsys.readouterr().err
    assert main(["vehicle", "show", str(mine)]) == 0


def test_write_refuses_the_packaged_vehicle_and_edits_a_copy(tmp_path, capsys):
    bench = tmp_path / "bench.csv"
    bench.write_text(BENCH)
    packaged = default_vehicle_path()
    before = packaged.read_bytes()
    assert main(["identify", "thrust", str(bench), "--vehicle", str(packaged), "--write"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "inside the installed package" in err[0] and "hil vehicle init" in err[0]
    assert packaged.read_bytes() == before
    mine = tmp_path / "mine.toml"
    assert main(["vehicle", "init", str(mine)]) == 0
    assert main(["identify", "thrust", str(bench), "--vehicle", str(mine), "--write"]) == 0
    assert "measured: bench.csv" in mine.read_text()


def test_sim_reports_the_rows_of_a_csv_and_the_records_of_a_tlog(tmp_path, capsys):
    csv = tmp_path / "turn.csv"
    assert main(["sim", "--programme", "turn", "--duration", "3", "--out", str(csv)]) == 0
    rows = len(csv.read_text().splitlines()) - 1
    assert f": {rows} rows -> " in capsys.readouterr().out
    tlog = tmp_path / "turn.tlog"
    assert main(["sim", "--programme", "turn", "--duration", "3", "--out", str(tlog)]) == 0
    from rov_hil.link.tlog import read_tlog

    assert f": {sum(1 for _ in read_tlog(tlog))} records -> " in capsys.readouterr().out


@pytest.mark.parametrize("argv, says", [
    (["sim", "--manoeuvre", "turn", "--duration", "5"], "--duration does not apply to --manoeuvre"),
    (["sim", "--plot", "p.png", "--out", "x.tlog"], "--plot applies to --manoeuvre only"),
    (["sim", "--manoeuvre", "turn", "--plot", "p.png"], "--plot draws the planned track of --manoeuvre survey"),
    (["run", "--sim", "--script", "survey", "--duration", "5"], "--duration does not apply to --script"),
    (["run", "--port", "/dev/null", "--seed", "3"], "--seed applies to the simulated sensor noise"),
    (["replay", "x.tlog", "--speed", "2"], "--speed applies to --console only"),
])
def test_an_option_that_does_not_apply_is_refused_in_one_line(argv, says, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    if "replay" in argv:
        assert main(["sim", "--programme", "turn", "--duration", "1", "--out", "x.tlog"]) == 0
        capsys.readouterr()
    before = sorted(os.listdir(tmp_path))
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0], err
    assert sorted(os.listdir(tmp_path)) == before


def test_lawnmower_names_the_argument_that_is_wrong(tmp_path, capsys):
    for option, value in (("--lanes", "0"), ("--speed", "3"), ("--depth", "-1"), ("--spacing", "0")):
        assert main(["mission", "lawnmower", "--out", str(tmp_path / "m.toml"), option, value]) == 2
        err = capsys.readouterr().err.strip()
        assert f"argument {option}:" in err and "\n" not in err
    assert not (tmp_path / "m.toml").exists()


def test_a_raw_32_byte_key_file_signs_the_link_and_the_status_line_says_so(tmp_path):
    key = tmp_path / "raw.key"
    key.write_bytes(os.urandom(32))
    tlog = tmp_path / "signed.tlog"
    proc = subprocess.run([str(HIL), "run", "--sim", "--headless", "--duration", "3.5", "--no-rrd",
                           "--signing-key", str(key), "--tlog", str(tlog)], capture_output=True, text=True,
                          timeout=60, env=ENV)
    assert proc.returncode == 0, proc.stderr
    status = [line for line in proc.stdout.splitlines() if line.startswith("t ")]
    assert status and all(", signed" in line for line in status)
    assert all("rtt -" not in line for line in status[1:]), status  # the round trip is measured


def test_script_survey_flies_the_readme_survey_and_writes_its_rrd(tmp_path):
    tlog = tmp_path / "survey.tlog"
    proc = subprocess.run([str(HIL), "run", "--sim", "--speed", "20", "--script", "survey", "--tlog", str(tlog)],
                          capture_output=True, text=True, timeout=240, env=ENV)
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "4 lanes of 10 m, 2 m apart, at 1.5 m depth" in out
    for name in ("cross-track RMSE", "maximum cross-track error", "depth RMSE", "survey time", "relay switches"):
        assert f"\n{name}: " in out, out
    assert "per minute per minute" not in out and "relay switches per minute" not in out
    assert tlog.with_suffix(".rrd").exists() and tlog.with_suffix(".rrd").stat().st_size > 10_000


def test_the_console_link_panel_says_whether_the_link_is_signed():
    from rov_hil.console.state import Snapshot
    from rov_hil.console.widgets.link_health import LinkHealthPanel
    from rov_hil.link.records import LinkHealth

    panel = LinkHealthPanel()
    for signed, word in ((True, "connected signed"), (False, "connected unsigned")):
        panel.show(Snapshot(health=LinkHealth(connected=True, heartbeat_age_s=0.2, signed=signed, command_rtt_s=0.012)))
        text = panel.render().plain
        assert text.startswith(word) and "cmd rtt 12 ms" in text
