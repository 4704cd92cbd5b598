"""The sweep spec: what it accepts, and a one-line error before anything runs for what it does not."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from rov_hil.campaign.spec import SpecError, load_spec, parse_spec

ENV = {**os.environ, "RERUN_ANALYTICS": "0"}

GOOD = """
[sweep]
name = "survey in a cross current"
manoeuvre = "survey"
draw = "random"
samples = 50
seed = 7
vehicles_per_task = 20

[vary]
"current.east_m_s" = { min = -0.2, max = 0.2 }
"controller.heading_kp" = { values = [2.0, 4.0] }
"effects.thruster_gain.port" = { min = 0.7, max = 1.0 }
"vehicle.damping_linear.surge" = { min = 4.0, max = 6.0 }

[mission]
lanes = 2

[success]
max_cross_track_m = 0.5
"""


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "spec.toml"
    p.write_text(textwrap.dedent(text), encoding="utf-8")
    return p


def test_a_good_spec_reads_whole(tmp_path):
    spec = load_spec(write(tmp_path, GOOD))
    assert spec.is_survey and spec.samples == 50 and spec.vehicles_per_task == 20
    assert [q.name for q in spec.vary] == ["current.east_m_s", "controller.heading_kp",
                                           "effects.thruster_gain.port", "vehicle.damping_linear.surge"]
    assert spec.mission["lanes"] == 2 and spec.mission["lane_length_m"] == 10.0  # defaults fill the rest
    table = spec.samples_table()
    assert table.shape == (50, 4)
    assert np.all((table[:, 0] >= -0.2) & (table[:, 0] <= 0.2))
    assert set(table[:, 1]) <= {2.0, 4.0}
    # the same spec draws the same samples (what --resume relies on)
    assert np.array_equal(table, load_spec(write(tmp_path, GOOD)).samples_table())


def test_a_grid_is_every_combination_times_the_repeats():
    spec = parse_spec({"sweep": {"programme": "straight", "draw": "grid", "repeats": 2},
                       "vary": {"vehicle.mass_kg": {"min": 14, "max": 16, "steps": 3},
                                "current.north_m_s": {"values": [0.0, 0.1]}}})
    table = spec.samples_table()
    assert table.shape == (12, 2)
    assert sorted(set(map(tuple, table))) == [(m, c) for m in (14.0, 15.0, 16.0) for c in (0.0, 0.1)]


BAD = [
    ("[sweep]\nmanoeuvre = 'survey'\nsamles = 10\n", "unknown key 'samles' in [sweep] (did you mean 'samples'?)"),
    ("[sweep]\nmanoeuvre = 'survey'\n[vary]\n'current.east_m_s' = { min = 0.2, max = 0.1 }\n",
     "min (0.2) must be below max (0.1)"),
    ("[sweep]\nmanoeuvre = 'survey'\n[vary]\n'current.east_m_s' = { min = -5, max = 0.1 }\n",
     "outside what the model accepts"),
    ("[sweep]\nmanoeuvre = 'survey'\n[vary]\n'current.east_m_s' = { min = 0, max = 0.1, step = 3 }\n",
     "unknown key 'step'"),
    ("[sweep]\nmanoeuvre = 'survey'\ndraw = 'grid'\n[vary]\n'current.east_m_s' = { min = 0, max = 0.1 }\n",
     "a grid needs steps"),
    ("[sweep]\nmanoeuvre = 'survey'\n[vary]\n'effects.gyro_bias.r_rad_s' = { min = 0, max = 0.1 }\n",
     "acts on the sensors"),
    ("[sweep]\nprogramme = 'prbs'\n[vary]\n'controller.heading_kp' = { min = 1, max = 3 }\n",
     "no controller to tune"),
    ("[sweep]\nmanoeuvre = 'survey'\n[vary]\n'vehicle.min_dwell_s' = { min = 0.01, max = 0.1 }\n",
     "a sweep varies vehicle."),
    ("[sweep]\nmanoeuvre = 'loop'\n", "the batch flies survey"),
    ("[sweep]\nprogramme = 'prbs'\n[misson]\nlanes = 3\n", "unknown table [misson] (did you mean 'mission'?)"),
    ("[sweep]\nmanoeuvre = 'survey'\nsamples = 0\n", "between 1 and 10,000,000"),
    ("[sweep]\nmanoeuvre = 'survey'\n[mission]\nlanes = 0\n", "[mission] lanes must be in [1, 50]"),
    ("[sweep]\nmanoeuvre = 'survey'\ndt_s = 0.05\n", "dt_s must be in [0.001, 0.01]"),
    ("[sweep]\nmanoeuvre = 'survey'\nprogramme = 'prbs'\n", "exactly one of"),
    ("[sweep\n", "not valid TOML"),
]


@pytest.mark.parametrize("text, message", BAD, ids=[m for _, m in BAD])
def test_a_bad_spec_is_one_line_naming_the_key(tmp_path, text, message):
    with pytest.raises(SpecError) as exc:
        load_spec(write(tmp_path, text))
    assert message in str(exc.value)
    assert "\n" not in str(exc.value)
    assert str(exc.value).startswith(str(tmp_path / "spec.toml"))


def test_the_command_refuses_a_bad_spec_before_starting_anything(tmp_path):
    spec = write(tmp_path, "[sweep]\nmanoeuvre = 'survey'\n[vary]\n'current.east' = { min = 0, max = 1 }\n")
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "rov_hil.cli.main", "campaign", "sweep", str(spec), "--out", str(out)],
                          capture_output=True, text=True, timeout=120, env=ENV)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "'current.east'" in lines[0], proc.stderr
    assert "cluster" not in proc.stderr  # no engine was started
    assert not out.exists()


def test_check_says_what_would_run_and_starts_nothing(tmp_path):
    spec = write(tmp_path, GOOD)
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "rov_hil.cli.main", "campaign", "sweep", str(spec), "--out", str(out),
                           "--check"], capture_output=True, text=True, timeout=120, env=ENV)
    assert proc.returncode == 0, proc.stderr
    assert "50 simulations (random) in 3 tasks of up to 20 vehicles" in proc.stdout
    assert "current.east_m_s: [-0.2, 0.2] uniform" in proc.stdout
    assert not out.exists() and "cluster" not in proc.stderr


def test_the_dashboard_line_gives_the_address_or_says_how_to_get_one():
    import importlib.util

    from rov_hil.campaign.engine import dashboard_note

    note = dashboard_note("http://127.0.0.1:8787/status")
    if importlib.util.find_spec("bokeh") is None:
        assert "unavailable" in note and "pip install" in note and "bokeh" in note
    else:
        assert note == "dashboard: http://127.0.0.1:8787/status"
