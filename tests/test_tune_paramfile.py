"""The parameter file `hil tune` writes: it round-trips, and MAVProxy's own loader reads it.

MAVProxy's `param load` is pymavlink's mavparm.MAVParmDict.load (mavproxy_param.py calls
it), so that loader reading the file is MAVProxy reading it; tools/mavproxy_check.py also
types `param load` into a real MAVProxy (the `mavproxy` fixture) connected to the emulated
firmware.
"""

from __future__ import annotations

import contextlib
import io
import math
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rov_hil.errors import UserError
from rov_hil.firmware_sim.params import float32
from rov_hil.tune.paramfile import read_params, write_params, write_qgc
from rov_hil.tune.space import FIELD_OF, TASK_DIMENSIONS, check_values, defaults, flight_settings, flyable

ROOT = Path(__file__).resolve().parents[1]

names = st.text(alphabet="ABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_", min_size=1, max_size=16).filter(
    lambda n: n[0].isalpha())
values = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False, width=32)


@settings(max_examples=60, deadline=None)
@given(table=st.dictionaries(names, values, min_size=1, max_size=30))
def test_every_value_round_trips_as_the_wire_carries_it(tmp_path_factory, table):
    path = tmp_path_factory.mktemp("p") / "t.params"
    write_params(path, table, ["a header line"])
    back = read_params(path)
    assert list(back) == list(table)
    assert all(float32(back[n]) == float32(v) for n, v in table.items())


@settings(max_examples=30, deadline=None)
@given(table=st.dictionaries(names, values, min_size=1, max_size=30))
def test_mavproxys_loader_reads_what_is_written(tmp_path_factory, table):
    from pymavlink.mavparm import MAVParmDict

    path = tmp_path_factory.mktemp("p") / "t.params"
    write_params(path, table, ["hil tune survey for AMC ROV-IV", "MAVProxy: param load FILE"])
    loaded = MAVParmDict()
    said = io.StringIO()
    with contextlib.redirect_stdout(said):
        assert loaded.load(str(path))
    assert "Invalid line" not in said.getvalue()
    assert {k: float32(v) for k, v in loaded.items()} == {k: float32(v) for k, v in table.items()}


def test_a_qgc_file_has_five_tab_fields_a_line_and_mavproxy_would_refuse_it(tmp_path):
    """Why there are two files: MAVProxy calls each of QGC's lines invalid."""
    from pymavlink.mavparm import MAVParmDict

    path = tmp_path / "t.params"
    write_qgc(path, {"HDG_KP": 5.5, "STEER_GAP_S": 0.8}, header=["tuned"])
    rows = [line.split("\t") for line in path.read_text().splitlines() if not line.startswith("#")]
    assert rows == [["1", "1", "HDG_KP", "5.5", "9"], ["1", "1", "STEER_GAP_S", "0.8", "9"]]
    said = io.StringIO()
    with contextlib.redirect_stdout(said):
        MAVParmDict().load(str(path))
    assert said.getvalue().count("Invalid line") == 2


@pytest.mark.parametrize("text,says", [
    ("HDG_KP 4 extra\n", ":1: not a parameter file line"),
    ("HDG_KP four\n", "'four' is not a number"),
    ("HDG_KP 4\nHDG_KP 5\n", ":2: HDG_KP is given twice"),
    ("A_NAME_LONGER_THAN_16 4\n", "is not a parameter name"),
    ("# only a comment\n", "no parameters"),
    ("HDG_KP nan\n", "not a finite number"),
])
def test_a_bad_file_is_one_line_naming_the_file_and_line(tmp_path, text, says):
    path = tmp_path / "bad.params"
    path.write_text(text)
    with pytest.raises(UserError) as err:
        read_params(path)
    assert str(path) in str(err.value) and says in str(err.value) and "\n" not in str(err.value)


def test_comments_and_commas_are_read_as_mavproxy_reads_them(tmp_path):
    path = tmp_path / "t.params"
    path.write_text("# tuned\nHDG_KP,5.5  # the heading gain\n\nSTEER_GAP_S\t0.8\n")
    assert read_params(path) == {"HDG_KP": 5.5, "STEER_GAP_S": 0.8}


MOST_DIMENSIONS = max(len(d) for d in TASK_DIMENSIONS.values())


@settings(max_examples=40, deadline=None)
@given(x=st.lists(st.floats(0.0, 1.0), min_size=MOST_DIMENSIONS, max_size=MOST_DIMENSIONS),
       task=st.sampled_from(list(TASK_DIMENSIONS)))
def test_every_point_of_the_search_is_a_value_the_vehicle_accepts(vehicle, x, task):
    dims = TASK_DIMENSIONS[task]
    chosen = {d.name: d.value(xi) for d, xi in zip(dims, x)}
    check_values(chosen, vehicle, source="search")  # raises if the table would refuse one
    params, cycle = flight_settings(chosen, vehicle)
    for d in dims:
        if d.name == "RELAY_CYCLE_S":
            assert cycle == chosen[d.name]
        else:
            assert float32(getattr(params, FIELD_OF[d.name])) == float32(chosen[d.name])
        assert d.value(d.position(chosen[d.name])) == chosen[d.name]


def test_the_defaults_are_what_the_vehicle_flies_untuned(vehicle):
    from rov_hil.control.autopilot import AutopilotParams

    params, cycle = flight_settings(defaults(vehicle), vehicle)
    untuned = AutopilotParams.for_budget(vehicle.relay_budget)
    assert all(float32(getattr(params, f)) == float32(getattr(untuned, f)) for f in untuned.__dataclass_fields__)
    assert set(defaults(vehicle)) == set(flyable())
    assert cycle == pytest.approx(1.2, abs=1e-6)  # cycle_for_budget of the packaged budget


def test_a_name_a_flight_cannot_apply_is_refused_with_the_closest_one(vehicle):
    with pytest.raises(UserError, match=r"HDG_KPP is not an autopilot parameter.*did you mean HDG_KP"):
        check_values({"HDG_KPP": 4.0}, vehicle, source="f.params")
    with pytest.raises(UserError, match=r"STEER_GAP_S=99 refused: range 0\.\.30"):
        check_values({"STEER_GAP_S": 99.0}, vehicle, source="f.params")


def test_a_real_mavproxy_loads_a_tuned_file_into_the_emulated_firmware(tmp_path, mavproxy):
    path = tmp_path / "tuned.params"
    write_params(path, {"HDG_KP": 5.5, "STEER_GAP_S": 0.791, "RELAY_CYCLE_S": 1.5, "DEPTH_KI": 0.0}, ["tuned"])
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "mavproxy_check.py"), mavproxy, "--param-load",
                           str(path)], capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "OK: MAVProxy loaded all 4 parameters" in proc.stdout


def test_the_choice_keeps_wear_low_near_the_best_and_never_tracks_worse_when_none_is_feasible():
    from rov_hil.tune.objective import Score, choose

    def s(track, ops, use):
        return Score(0.6, math.inf, track, track, ops, ops, use, 0, 1)

    # feasible: the fewest operations within 5 % of the best tracking, not the best itself
    assert choose([("start", s(0.20, 300, 0.9)), ("best", s(0.100, 280, 0.55)), ("near", s(0.104, 150, 0.3)),
                   ("far", s(0.2, 50, 0.1))], 0.05) == "near"
    # none feasible: the least violation among those no worse than the start
    assert choose([("start", s(9.0, 344, 1.5)), ("worse", s(23.0, 192, 0.8)), ("better", s(7.0, 250, 1.1))],
                  0.05) == "better"
    assert choose([("start", s(9.0, 344, 1.5)), ("worse", s(23.0, 192, 0.8))], 0.05) == "start"


def test_a_tune_is_confirmed_only_where_it_tracks_no_worse_in_the_mean_and_the_worst_draw():
    from rov_hil.tune.objective import Score, confirmed

    def s(mean, worst, use=0.5):
        return Score(1.0, math.inf, mean, worst, 100, 100, use, 0, 5)

    assert confirmed(s(0.02, 0.03), s(0.015, 0.025))
    assert confirmed(s(0.02, 0.03), s(0.02, 0.03))  # the start chosen again
    assert not confirmed(s(0.0185, 0.0192), s(0.0149, 0.0196))  # better in the mean, worse in the worst draw
    assert not confirmed(s(0.02, 0.03), s(0.025, 0.028))
    assert not confirmed(s(0.02, 0.03), s(0.01, 0.02, use=1.2))  # tracks better, wears the relays out
    # a start over its budget: any tune that breaks it less is progress, whatever it tracks
    assert confirmed(s(9.0, 9.6, use=1.5), s(12.0, 13.0, use=0.8))
    assert confirmed(s(9.0, 9.6, use=1.5), s(8.0, 9.0, use=1.2))
    assert not confirmed(s(9.0, 9.6, use=1.5), s(8.0, 9.0, use=1.6))


def test_a_candidate_over_the_tasks_operations_cap_is_infeasible_even_within_each_relays_budget():
    from rov_hil.tune.flights import FlightResult
    from rov_hil.tune.objective import choose, score

    def flights(track, ops, use):
        return [FlightResult(track, ops, use, "P_EN", True)]

    # each relay within its budget, but 445 operations a minute in all against the cap of 300
    busy = score(flights(0.128, 445, 0.90), 1.0, 300.0)
    calm = score(flights(0.140, 280, 0.85), 1.0, 300.0)
    assert not busy.feasible and calm.feasible
    assert busy.violation == pytest.approx(445 / 300 - 1)
    assert busy.fitness > calm.fitness
    assert choose([("start", busy), ("calm", calm)], 0.05) == "calm"
    # without a cap, the busy one tracks best and is the choice
    assert choose([("start", score(flights(0.128, 445, 0.90))), ("calm", score(flights(0.140, 280, 0.85)))],
                  0.05) == "start"
    assert score(flights(0.1, 100, 0.5)).as_json()["ops_max_per_min"] is None
