"""Bad input, each refused with one clear line and a non-zero exit where it is a command,
and nothing lost: broken vehicle files, wrong command lines, non-finite boot parameters,
damaged flight logs (read up to the damage, which is reported). PARAM_SET with NaN,
infinity or out of range values: tests/test_firmware_params.py; MANUAL_CONTROL out of
range: tests/test_firmware_drive.py."""

from __future__ import annotations

import re

import pytest

from rov_hil.cli.main import main
from rov_hil.firmware_sim.__main__ import main as firmware_main
from rov_hil.link.flightlog import read_flight
from rov_hil.model import default_vehicle_path


@pytest.fixture
def one_line(capsys):
    """Run `-m rov_hil.cli.main ...` or `-m firmware_sim ...` (in this process: the same main() the
    module runs) and return its one stderr line, checking exit code 2."""

    def run(argv: list[str], prefix: str) -> str:
        assert argv[0] == "-m"
        entry = main if argv[1] == "rov_hil.cli.main" else firmware_main
        capsys.readouterr()
        try:
            code = entry(argv[2:])
        except SystemExit as exc:  # argparse
            code = exc.code
        err = capsys.readouterr().err
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert code == 2, (code, err)
        assert len(lines) == 1 and lines[0].startswith(prefix), err
        return lines[0]

    return run


@pytest.fixture(scope="module")
def broken_vehicle(tmp_path_factory):
    path = tmp_path_factory.mktemp("veh") / "broken.toml"
    text = default_vehicle_path().read_text()
    path.write_text(re.sub(r"mass_kg = [0-9.]+", "mass_kg = nan", text, count=1))
    return path


def test_a_broken_vehicle_file_is_one_line_naming_key_and_file_on_both_ends(broken_vehicle, one_line):
    for argv, prefix in ((["-m", "rov_hil.cli.main", "run", "--sim", "--headless"], "hil run: "),
                         (["-m", "rov_hil.firmware_sim", "--port", "fd:0"], "firmware_sim: ")):
        msg = one_line(argv + ["--vehicle", str(broken_vehicle)], prefix)
        assert "broken.toml" in msg and "mass_kg" in msg and "finite" in msg


@pytest.mark.parametrize(
    "argv, prefix, text",
    [
        (["-m", "rov_hil.cli.main", "run"], "hil run: ", "one of the arguments --port --sim"),
        (
            ["-m", "rov_hil.cli.main", "run", "--sim", "--baud", "fast"],
            "hil run: ",
            "argument --baud: 'fast' is not a whole number",
        ),
        (
            ["-m", "rov_hil.cli.main", "run", "--sim", "--port", "/dev/ttyACM0"],
            "hil run: ",
            "not allowed with argument",
        ),
        (["-m", "rov_hil.firmware_sim"], "firmware_sim: ", "the following arguments are required: --port"),
        (
            ["-m", "rov_hil.firmware_sim", "--port", "fd:0", "--start-attitude", "0,90"],
            "firmware_sim: ",
            "three finite numbers",
        ),
        (
            ["-m", "rov_hil.firmware_sim", "--port", "fd:0", "--param", "FS_GCS_TIMEOUT=nan"],
            "firmware_sim: ",
            "not finite",
        ),
        (["-m", "rov_hil.firmware_sim", "--port", "fd:0", "--param", "FS_GCS_TIMEOUT=1e9"], "firmware_sim: ", "range"),
        (
            ["-m", "rov_hil.firmware_sim", "--port", "fd:0", "--speed", "inf"],
            "firmware_sim: ",
            "--speed must be positive",
        ),
    ],
)
def test_wrong_command_lines_are_one_line_and_exit_2(argv, prefix, text, one_line):
    assert text in one_line(argv, prefix)


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    tlog = tmp_path_factory.mktemp("flight") / "flight.tlog"
    assert main(["sim", "--programme", "mixed", "--duration", "4", "--out", str(tlog)]) == 0
    return tlog


def test_a_log_cut_mid_record_is_replayed_up_to_the_cut_and_the_cut_is_reported(flight, tmp_path, capsys):
    cut = tmp_path / "cut.tlog"
    data = flight.read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 3 + 5])  # a power cut in the middle of a record
    capsys.readouterr()
    assert main(["replay", str(cut)]) == 0
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and re.match(
        r"hil replay: .*cut\.tlog: truncated at byte \d+; replayed up to the damage", err[0]
    ), err
    assert cut.with_suffix(".rrd").exists()
    whole = read_flight(flight)
    part = read_flight(cut)
    assert 0.6 < len(part.attitude) / len(whole.attitude) < 0.7  # everything before the cut


def test_a_corrupted_log_is_read_around_the_damage_for_diagnose(flight, tmp_path):
    bad = tmp_path / "corrupt.tlog"
    data = flight.read_bytes()
    half = len(data) // 2
    bad.write_bytes(data[:half] + b"\x00garbage\xfd\x09" + bytes(range(256)) + data[half:])
    f = read_flight(bad)
    assert any(
        n.startswith("log damaged: ") and "in 1 place(s), first at byte" in n and "read around the damage" in n
        for n in f.problems()
    ), f.problems()
    assert len(f.attitude) >= len(read_flight(flight).attitude) - 2  # at most the record hit is lost


def test_diagnose_and_replay_of_something_that_is_no_flight_log_say_so_in_one_line(tmp_path, one_line):
    junk = tmp_path / "junk.tlog"
    junk.write_bytes(bytes(range(256)) * 20)
    msg = one_line(["-m", "rov_hil.cli.main", "diagnose", str(junk), "--no-rrd"], "hil diagnose: ")
    assert "junk.tlog: not a flight log" in msg
    missing = one_line(["-m", "rov_hil.cli.main", "replay", str(tmp_path / "none.tlog")], "hil replay: ")
    assert "no such flight log" in missing
