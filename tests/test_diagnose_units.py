"""Pieces of the diagnosis on their own: noise estimates, relay voltages, start states, the
naming rules, the localisation's regimes, the harness's draws."""

from __future__ import annotations

import random
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rov_hil.diagnose.data import Channel, FlightData, noise_sigma, smoothed_at
from rov_hil.diagnose.harness import HARNESS_EFFECTS, draw_effect
from rov_hil.diagnose.localise import regimes_at
from rov_hil.diagnose.segments import voltage_grid
from rov_hil.diagnose.select import Score, decide
from rov_hil.model import load_vehicle
from rov_hil.model.effects import check_effect


def _data(servo_t, levels, supply=12.0) -> FlightData:
    return FlightData("<test>", {}, {}, np.asarray(servo_t, float), np.asarray(levels, float),
                      np.array([0.0]), np.array([supply]), [(0.0, 100.0)])


@settings(max_examples=25, deadline=None)
@given(sigma=st.floats(1e-4, 1e-1), seed=st.integers(0, 10**6))
def test_noise_estimate_recovers_white_noise_on_a_smooth_signal(sigma, seed):
    rng = np.random.default_rng(seed)
    t = np.arange(0, 60, 0.02)
    y = 0.3 * np.sin(0.7 * t) + 0.05 * t + rng.normal(0, sigma, t.size)
    assert noise_sigma(y) == pytest.approx(sigma, rel=0.15)


def test_a_relay_switching_inside_a_step_gets_the_voltage_of_the_step_mean_thrust():
    vehicle = load_vehicle()  # switch delay 10 ms, deadband 2 V
    data = _data([0.0, 1.005], [[0, 0, 0], [1, 0, -1]])
    v = voltage_grid(data, np.array([0.0]), 100, 0.02, vehicle)  # (steps, 3, 1)
    # Contacts close at 1.015 s: the step [1.00, 1.02) is on for 25% of it.
    step = 50
    assert v[step - 1, :, 0] == pytest.approx([0, 0, 0])
    assert v[step, 0, 0] == pytest.approx(2.0 + 0.25 * (12.0 - 2.0))
    assert v[step, 2, 0] == pytest.approx(-(2.0 + 0.25 * (12.0 - 2.0)))
    assert v[step + 1, :, 0] == pytest.approx([12.0, 0.0, -12.0])


def test_start_state_smoothing_is_unbiased_on_a_curve_and_quieter_than_a_sample():
    rng = np.random.default_rng(1)
    t = np.arange(0, 10, 0.02)
    truth = 0.2 * np.sin(3.0 * t)  # a roll oscillation
    ch = Channel("p_rad_s", t, truth + rng.normal(0, 0.002, t.size), 0.002)
    at = np.linspace(1, 9, 200)
    err = smoothed_at(ch, at, 0.15) - 0.2 * np.sin(3.0 * at)
    assert abs(err.mean()) < 3e-4
    assert err.std() < 0.7 * 0.002


@pytest.mark.parametrize("after_switch_s", [0.02, 0.06, 0.10])
def test_a_start_rate_just_after_a_relay_switch_is_read_from_the_rate_after_it(after_switch_s):
    # A spin reversed: from the switch on the yaw rate swings from -1.7 to +1.7 rad/s as a
    # first-order response. A window across the kink misses the rate by tens of times the
    # gyro's noise (0.002 rad/s); one that stops at the switch, by less than three.
    t = np.arange(0, 4, 0.02)
    switch_s = 2.0
    truth = lambda s: np.where(s < switch_s, -1.7, -1.7 + 3.4 * (1 - np.exp(-(s - switch_s) / 0.25)))
    ch = Channel("r_rad_s", t, truth(t), 0.002)
    at = np.array([switch_s + after_switch_s])
    across = smoothed_at(ch, at, 0.15) - truth(at)
    stopped = smoothed_at(ch, at, 0.15, breaks_s=np.array([1.0, switch_s, 3.5])) - truth(at)
    assert abs(across[0]) > 10 * 0.002
    assert abs(stopped[0]) < 3 * 0.002


def _score(effect, total, bic=-100.0, status="fitted"):
    return Score(effect, status, total, 1.0 - total / 10.0, bic, bic, 1)


def test_nothing_beating_the_nominal_model_by_the_margin_is_none():
    d = decide([_score("current", 9.0), _score("buoyancy_offset", 9.5)])  # 10% better only
    assert d.effect == "none" and d.chosen is None


def test_a_clear_improvement_without_bic_evidence_is_still_none():
    d = decide([_score("current", 5.0, bic=+3.0)])
    assert d.effect == "none"


def test_a_clear_winner_is_named():
    d = decide([_score("current", 1.05), _score("buoyancy_offset", 3.0), _score("tether_drag", 9.9)])
    assert d.effect == "current" and d.chosen == "current" and not d.tied


def test_two_candidates_explaining_the_data_equally_well_are_ambiguous():
    d = decide([_score("current", 1.05, bic=-500), _score("tether_drag", 1.07, bic=-495), _score("gyro_bias", 9.0)])
    assert d.effect == "ambiguous"
    assert d.tied == ["current", "tether_drag"]
    assert d.chosen == "current"  # the vehicle file gets the better of the two


def test_regimes_are_read_from_the_relay_states():
    data = _data([0, 1, 2, 3, 4, 5], [[0, 0, 0], [1, 1, 0], [-1, -1, 0], [1, -1, 0], [0, 0, 1], [0, 0, -1]])
    r = regimes_at(data, np.array([0.5, 1.5, 2.5, 3.5, 4.5, 5.5]))
    assert r["thrusters off"].tolist() == [True, False, False, False, False, False]
    assert r["forward"].tolist() == [False, True, False, False, False, False]
    assert r["reverse"].tolist() == [False, False, True, False, False, False]
    assert r["turning"].tolist() == [False, False, False, True, False, False]
    assert r["diving"].tolist() == [False, False, False, False, True, False]
    assert r["surfacing"].tolist() == [False, False, False, False, False, True]


@pytest.mark.parametrize("effect", HARNESS_EFFECTS)
def test_the_harness_draws_valid_effect_tables_of_the_library(effect):
    rng = random.Random(7)
    for _ in range(20):
        table = draw_effect(effect, rng)
        check_effect(effect, table)  # names and bounds of the library
        assert table


def test_replaying_a_noise_free_flight_at_the_diagnosis_step_leaves_far_less_than_sensor_noise(tmp_path):
    from rov_hil.diagnose.data import prepare
    from rov_hil.diagnose.fit import make_context, replay_frozen
    from rov_hil.diagnose.segments import plan_segments
    from rov_hil.diagnose.workflow import REPLAY_DT_S
    from rov_hil.link.flightlog import read_flight
    from rov_hil.model.programmes import programme
    from rov_hil.model.simulator import initial_state
    from rov_hil.sim.sensors import SensorNoise
    from rov_hil.sim.simflight import fly_programme

    vehicle = load_vehicle()
    path = tmp_path / "clean.tlog"
    fly_programme(vehicle, programme("mixed", seed=7), 60.0, path, seed=1, noise=SensorNoise.ideal(),
                  state0=initial_state((0.0, 0.0, 5.0)))
    data = prepare(read_flight(path), vehicle)
    ctx = make_context(data, vehicle, plan_segments(data, dt_s=REPLAY_DT_S))
    (rep,) = replay_frozen(ctx, "train", [(None, None)])
    noise = SensorNoise()  # what a real flight's sensors add
    sensor = {"depth_m": noise.pressure_hPa * 100 / (1000 * 9.81), "north_m": noise.position_m,
              "east_m": noise.position_m, "u_m_s": noise.velocity_m_s, "v_m_s": noise.velocity_m_s,
              "w_m_s": noise.velocity_m_s, "roll_rad": noise.attitude_rad, "pitch_rad": noise.attitude_rad,
              "yaw_rad": noise.attitude_rad, "p_rad_s": noise.gyro_rad_s, "q_rad_s": noise.gyro_rad_s,
              "r_rad_s": noise.gyro_rad_s}
    for channel, rmse in rep.rmse.items():
        assert rmse < 0.5 * sensor[channel], channel


def test_the_compiled_sample_interpolation_gives_the_numpy_residuals(monkeypatch):
    from rov_hil.diagnose.data import prepare
    from rov_hil.diagnose.replays import row_layout
    from rov_hil.diagnose.sampling import residual_rows
    from rov_hil.diagnose.segments import plan_segments, segment_set
    from rov_hil.link.flightlog import read_flight
    from rov_hil.model import batch_kernel
    from rov_hil.model.programmes import programme
    from rov_hil.model.simulator import initial_state, simulate_batch
    from rov_hil.sim.simflight import fly_programme

    if batch_kernel.sampler() is None:
        pytest.skip("numba not installed")
    vehicle = load_vehicle()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "f.tlog"
        fly_programme(vehicle, programme("mixed", seed=3), 30.0, path, seed=2, state0=initial_state((0.0, 0.0, 4.0)))
        data = prepare(read_flight(path), vehicle)
    plan = plan_segments(data)
    sset = segment_set(data, plan, plan.train, vehicle)
    K = 3
    rng = np.random.default_rng(0)
    x0 = np.tile(sset.x0, (1, K))
    x0[7:13] += rng.normal(0.0, 0.02, x0[7:13].shape)  # three different variants
    traj = simulate_batch(x0, np.tile(sset.volts, (1, 1, K)), plan.dt_s, vehicle)
    bias = rng.normal(0.0, 1e-3, (K, 3))
    rows = row_layout(data, sset)
    layout = [(name, rows.slices[name]) for name in rows.channels]
    assert "yaw_rad" in rows.channels and "r_rad_s" in rows.channels
    fast = residual_rows(traj, sset, bias, layout, rows.n)
    monkeypatch.setattr(batch_kernel, "sampler", lambda: None)
    slow = residual_rows(traj, sset, bias, layout, rows.n)
    assert fast.shape == slow.shape == (K, rows.n)
    assert np.allclose(fast, slow, rtol=0, atol=1e-12)
    # Each block is its channel's model minus measurement, by hand at a few samples: the
    # modelled yaw rate with the variant's gyro bias, the yaw angle wrapped.
    from rov_hil.core.attitude import euler_from_quaternion, wrap_pi

    for name in ("r_rad_s", "yaw_rad"):
        sm, sl = sset.samples[name], rows.slices[name]
        for k in range(K):
            for m in (0, len(sm.y) // 2, len(sm.y) - 1):
                col, i0, f = k * sset.n + sm.seg[m], sm.step[m], sm.frac[m]
                state = traj[i0, :, col] * (1.0 - f) + traj[min(i0 + 1, len(traj) - 1), :, col] * f
                if name == "r_rad_s":
                    want = state[12] + bias[k, 2] - sm.y[m]
                else:
                    want = wrap_pi(euler_from_quaternion(*(float(v) for v in state[3:7]))[2] - sm.y[m])
                assert fast[k, sl][m] == pytest.approx(want, abs=1e-12), (name, k, m)


def test_the_compiled_normal_equations_are_numpys_to_the_last_bit(monkeypatch):
    from rov_hil.diagnose import lm
    from rov_hil.diagnose.replays import Evaluation, Nuisance, Rows

    if lm._segment_sums is None:
        pytest.skip("numba not installed")
    rng = np.random.default_rng(5)
    S, n, k, m = 7, 400, 3, 4
    seg = np.sort(rng.integers(0, S - 1, n))  # the last segment has no rows: its sums stay zero
    rows = Rows(("x",), {"x": slice(0, n)}, seg, np.ones(n))
    ev = Evaluation(np.zeros(k), rng.normal(0, 1e-3, (S, m)), rng.normal(size=n), {})
    ev.j_theta, ev.j_eta = rng.normal(size=(n, k)), rng.normal(size=(n, m))
    ev.j_theta[:, 1] = 0.0  # a parameter the flight does not see
    nuis = Nuisance((7, 8, 9, 12), (0.1, 0.03, 0.05, 0.01), (1e-3,) * 4)
    fast = lm.normal_equations(ev, rows, nuis, S)
    monkeypatch.setattr(lm, "_segment_sums", None)
    slow = lm.normal_equations(ev, rows, nuis, S)
    for name in ("A", "B", "D", "g_theta", "g_eta"):
        assert np.array_equal(getattr(fast, name), getattr(slow, name)), name
    assert np.all(fast.B[-1] == 0.0) and np.allclose(fast.D[-1], np.diag(1.0 / np.array(nuis.prior_sigma) ** 2))


def test_the_plotted_yaw_tracks_sit_on_the_measured_tracks_branch(tmp_path):
    # The model's yaw track is measured + residual; with the measured samples unwrapped on
    # their own, each segment set started on its own branch and sat whole turns away.
    from rov_hil.diagnose.plots import _tracks
    from rov_hil.diagnose.workflow import diagnose
    from rov_hil.model.programmes import programme
    from rov_hil.model.simulator import initial_state
    from rov_hil.sim.simflight import fly_programme

    vehicle = load_vehicle()
    path = tmp_path / "turns.tlog"
    fly_programme(vehicle, programme("mixed", seed=7), 75.0, path, seed=4, state0=initial_state((0.0, 0.0, 5.0)))
    d = diagnose(path, vehicle, workers=1, progress=False)
    ch = d.data.channels["yaw_rad"]
    measured = np.unwrap(ch.values)
    assert np.ptp(measured) > 2 * np.pi  # the flight turns through more than a full circle
    for t, _, y, nom, aug, _ in _tracks(d, "yaw_rad"):
        assert np.abs(y - np.interp(t, ch.t_s, measured)).max() < 0.1
        assert np.abs(nom - y).max() < np.pi and np.abs(aug - y).max() < np.pi


def _write_png(path):
    path.write_bytes(b"\x89PNG")


def _broken_plot(path):
    raise ValueError("no data to plot")


@pytest.mark.parametrize("workers", [1, 2])
def test_the_report_plots_are_drawn_on_the_workers_and_a_failure_is_named(tmp_path, workers):
    from rov_hil.diagnose.plots import Plotter

    jobs = [(_write_png, tmp_path / f"p{i}.png") for i in range(5)]
    with Plotter(jobs, workers) as plotting:
        pass
    assert plotting.failed == "" and all((tmp_path / f"p{i}.png").exists() for i in range(5))
    with Plotter(jobs[:2] + [(_broken_plot, tmp_path / "bad.png")], workers) as plotting:
        pass
    assert plotting.failed == "bad.png: ValueError: no data to plot"
