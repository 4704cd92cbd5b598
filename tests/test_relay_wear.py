"""Relay wear: operations per physical relay, the switching budget, and the board's lifetime counts."""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rov_hil.core.wear import (
    RELAY_NAMES,
    RelayBudget,
    WearTracker,
    count_ops,
    projected_life_h,
    transition_ops,
    wear_from_levels,
)
from rov_hil.model import RelayBank, VehicleFileError, default_vehicle_path, load_vehicle
from rov_hil.model.relays import cycle_for_budget

DT = 0.005


@pytest.mark.parametrize("before,after,ops", [
    (0, 1, (1, 0)), (1, 0, (1, 0)),  # forward: ENABLE only
    (0, -1, (1, 1)), (-1, 0, (1, 1)),  # reverse: REVERSE with ENABLE low, then ENABLE
    (1, -1, (2, 1)), (-1, 1, (2, 1)),  # a reversal: ENABLE off, REVERSE, ENABLE on
    (1, 1, (0, 0)),
])
def test_a_level_change_costs_the_operations_of_the_safe_relay_sequence(before, after, ops):
    assert transition_ops(before, after) == ops


def test_operations_are_counted_per_physical_relay_and_never_below_the_level_changes():
    ops, changes = count_ops([(0, 0, 0), (1, 0, -1), (-1, 0, -1), (0, 1, 0)])
    assert ops == {"P_EN": 4, "P_REV": 2, "S_EN": 1, "S_REV": 0, "V_EN": 2, "V_REV": 2}
    assert changes == 6 and sum(ops.values()) >= changes


def test_projected_life_is_rated_operations_over_the_rate():
    assert projected_life_h(100_000, 100.0) == pytest.approx(100_000 / 6000)
    assert math.isinf(projected_life_h(100_000, 0.0))
    w = wear_from_levels([0.0, 30.0, 60.0], [(0, 0, 0), (1, 0, 0), (0, 0, 0)])
    assert w.per_min("P_EN") == pytest.approx(2.0) and w.worst_relay == "P_EN"
    assert w.min_life_h == pytest.approx(100_000 / 120.0)


@settings(max_examples=40, deadline=None)
@given(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0))
def test_synchronous_time_proportioning_averages_to_the_demand_and_switches_at_most_twice_a_cycle(a, b):
    bank = RelayBank(2, mode="synchronous", min_dwell_s=0.05, switch_delay_s=0.0, cycle_s=1.0)
    t, total = 0.0, [0.0, 0.0]
    n = int(30.0 / DT)
    for _ in range(n):
        levels = bank.command(t, (a, b))
        total = [s + lv for s, lv in zip(total, levels)]
        t += DT
    for demand, s in zip((a, b), total):
        assert s / n == pytest.approx(demand, abs=0.03)
    # ENABLE: one pick-up and one drop-out per cycle at most (30 cycles), plus the first.
    ops = bank.operations
    assert ops["P_EN"] <= 2 * 31 and ops["S_EN"] <= 2 * 31


def test_partial_demands_on_one_cycle_switch_the_pair_together():
    bank = RelayBank(2, mode="synchronous", min_dwell_s=0.05, switch_delay_s=0.0, cycle_s=2.0)
    ons = []
    t = 0.0
    while t < 10.0:
        before = bank.levels
        after = bank.command(t, (0.5, 0.4))
        ons += [(round(t, 3), i) for i in range(2) if before[i] == 0 and after[i] == 1]
        t += DT
    starts = sorted({t for t, _ in ons})
    assert all(abs(s / 2.0 - round(s / 2.0)) < 1e-6 for s in starts)  # both pick up at each cycle's start


def test_a_tiny_demand_rounds_to_off_and_is_paid_back_later():
    bank = RelayBank(1, mode="synchronous", min_dwell_s=0.05, switch_delay_s=0.0, cycle_s=1.0, min_pulse_s=0.1)
    t, on = 0.0, 0
    while t < 40.0:
        on += bank.command(t, (0.02,))[0]
        t += DT
    assert on * DT == pytest.approx(0.02 * 40.0, abs=0.12)  # the mean is kept
    assert bank.operations["P_EN"] <= 2 * 8 + 2  # pulses of >= 0.1 s, not one per cycle


def test_the_budget_chooses_the_cycle_and_a_longer_life_means_a_longer_cycle():
    short, long_ = (
        cycle_for_budget(RelayBudget(target_life_h=5), 0.05),
        cycle_for_budget(RelayBudget(target_life_h=40), 0.05),
    )
    assert long_ == pytest.approx(8 * short)
    # a steady half demand stays within the budget's rate per relay
    budget = RelayBudget(target_life_h=10)
    bank = RelayBank(1, mode="synchronous", budget=budget, switch_delay_s=0.0)
    t = 0.0
    while t < 120.0:
        bank.command(t, (0.5,))
        t += DT
    assert bank.wear(120.0).per_min("P_EN") <= budget.allowed_per_min("P_EN")


def test_with_priority_wear_the_bank_refuses_switch_ons_the_budget_cannot_pay_but_always_switches_off():
    budget = RelayBudget(enable_rated_ops=1000, target_life_h=1.0, priority="wear")  # 16.7 operations a minute
    bank = RelayBank(
        1, mode="threshold", on_threshold=0.5, off_threshold=0.25, min_dwell_s=0.05, switch_delay_s=0.0, budget=budget
    )
    t = 0.0
    while t < 120.0:  # a chattering demand: 5 Hz on/off
        d = 1.0 if int(t * 10) % 2 == 0 else 0.0
        levels = bank.command(t, (d,))
        if d == 0.0:
            assert levels == (0,)  # off is never refused
        t += DT
    assert bank.refused_count > 0
    # the bucket's burst (60 s of the rate) plus the rate for 120 s, never more
    assert bank.operations["P_EN"] <= budget.allowed_per_min("P_EN") * 3 + 2
    tracking = RelayBank(
        1,
        mode="threshold",
        min_dwell_s=0.05,
        switch_delay_s=0.0,
        budget=RelayBudget(enable_rated_ops=1000, target_life_h=1.0, priority="tracking"),
    )
    t = 0.0
    while t < 10.0:
        tracking.command(t, (1.0 if int(t * 10) % 2 == 0 else 0.0,))
        t += DT
    assert tracking.refused_count == 0 and tracking.operations["P_EN"] >= 90


def _vehicle_file(tmp_path, budget_text: str):
    text = default_vehicle_path().read_text()
    text = text[: text.index("[relays.budget]")]  # the packaged budget, replaced by the test's
    path = tmp_path / "v.toml"
    path.write_text(text + "\n[relays.budget]\n" + budget_text + "\n")
    return path


def test_the_vehicle_file_gives_the_budget_and_validates_it_in_one_line(tmp_path):
    v = load_vehicle(_vehicle_file(tmp_path, "enable_rated_ops = 200000\ntarget_life_h = 50\npriority = 'tracking'"))
    assert v.relay_budget == RelayBudget(enable_rated_ops=200000, target_life_h=50, priority="tracking")
    assert load_vehicle().relay_budget.enable_rated_ops == 100_000
    for bad, expected in [
        ("target_life_h = 0", "key 'target_life_h' in [relays.budget] must be positive"),
        ("enable_rated_ops = 'many'", "key 'enable_rated_ops' in [relays.budget] must be a number"),
        ("priority = 'speed'", "key 'priority' in [relays.budget] must be 'wear' or 'tracking'"),
        ("target_lfe_h = 3", "unknown key 'target_lfe_h' in [relays.budget] (did you mean 'target_life_h'?)"),
    ]:
        with pytest.raises(VehicleFileError) as exc:
            load_vehicle(_vehicle_file(tmp_path, bad))
        assert expected in str(exc.value) and "\n" not in str(exc.value)


def test_the_console_tracker_warns_when_the_rate_would_wear_a_relay_out_before_the_set_hours():
    tr = WearTracker(window_s=60.0, budget=RelayBudget(target_life_h=10))
    t = 0.0
    for i in range(600):  # port switching every 0.1 s: 600 operations a minute
        tr.levels(t, (i % 2, 0, 0))
        t += 0.1
    assert tr.per_min("P_EN") == pytest.approx(600, rel=0.05)
    assert tr.warning() is not None and "P_EN" in tr.warning()  # 100000 / 600 per minute = 2.8 h < 10 h
    quiet = WearTracker(budget=RelayBudget(target_life_h=10))
    for i in range(600):
        quiet.levels(i * 0.1, (1 if i >= 300 else 0, 0, 0))
    assert quiet.warning() is None
    quiet.set_lifetime("P_EN", 99_999)  # a worn relay: the little that is left goes in no time
    quiet.levels(60.1, (0, 0, 0))
    assert quiet.warning() is not None


def _drive_and_read(state_path, speed=20.0):
    from rov_hil.link.pty_pair import sim_link

    with sim_link(speed=speed, extra_args=("--state", str(state_path))) as (sim, link):
        before = {n: link.param_get(f"RLY_OPS_{n}").value for n in RELAY_NAMES}
        refused = link.param_set("RLY_OPS_P_EN", 0.0)  # read-only: the old value comes back
        assert link.set_mode("MANUAL").result == 0 and link.arm().result == 0
        import time

        for k in range(8):  # forward and back four times: port and starboard ENABLE and REVERSE
            link.manual_control(1000 if k % 2 == 0 else -1000, 0, 500, 0)
            end = time.monotonic() + 0.5 / speed
            while time.monotonic() < end:
                link.poll(0.005)
        link.manual_control(0, 0, 500, 0)
        link.disarm()
        after = {n: link.param_get(f"RLY_OPS_{n}").value for n in RELAY_NAMES}
    return before, refused.value, after


def test_the_firmware_counts_operations_per_relay_and_keeps_them_across_power_cycles(tmp_path):
    state = tmp_path / "relay_ops.json"
    before, refused, after = _drive_and_read(state)
    assert before == dict.fromkeys(RELAY_NAMES, 0.0) and refused == 0.0
    assert after["P_EN"] >= 4 and after["P_REV"] >= 2 and after["S_EN"] >= 4 and after["V_EN"] == 0
    saved = json.loads(state.read_text())["relay_ops"]
    assert saved == {n: int(v) for n, v in after.items()}
    again, _, more = _drive_and_read(state)  # the next power cycle starts from the saved totals
    assert again == after and more["P_EN"] > after["P_EN"]


def test_a_broken_state_file_is_one_line_and_kept(tmp_path):
    import subprocess
    import sys

    state = tmp_path / "relay_ops.json"
    state.write_text("{not json")
    proc = subprocess.run(
        [sys.executable, "-m", "rov_hil.firmware_sim", "--port", "/dev/null", "--state", str(state)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "not a relay state file" in proc.stderr
    assert state.read_text() == "{not json"


def test_the_console_shows_each_relays_count_and_rate_and_a_warning_a_pilot_cannot_miss(tmp_path):
    import asyncio
    import dataclasses
    import time

    from rov_hil.console.app import build_app
    from rov_hil.console.widgets import StatusPanel, ThrusterPanel, WearBanner
    from rov_hil.link.pty_pair import SimVehicle
    from rov_hil.link.vehicle_link import VehicleLink

    # Relays rated for 300 operations that must last 10 h: any real switching is too much.
    fragile = dataclasses.replace(
        load_vehicle(), relay_budget=RelayBudget(enable_rated_ops=300, reverse_rated_ops=300, target_life_h=10)
    )
    with SimVehicle(speed=1.0, extra_args=("--state", str(tmp_path / "ops.json"))) as sim:
        link = VehicleLink.open(sim.path, sim.baud)
        try:
            app = build_app(link, vehicle=fragile)

            async def scenario():
                async with app.run_test(size=(120, 40)) as pilot:
                    status = app.screen.query_one(StatusPanel)
                    deadline = time.monotonic() + 8
                    while not status.heard and time.monotonic() < deadline:
                        await pilot.pause(0.05)
                    await pilot.press("A")
                    await pilot.press("y")
                    end = time.monotonic() + 7.0
                    k = 0
                    while time.monotonic() < end:  # forward, let go, forward: ENABLE operations
                        for _ in range(6):
                            await pilot.press("w" if k % 2 == 0 else "s")
                            await pilot.pause(0.04)
                        await pilot.pause(0.8)
                        k += 1
                    banner = app.screen.query_one(WearBanner)
                    deadline = time.monotonic() + 5
                    while not banner.has_class("-warn") and time.monotonic() < deadline:
                        await pilot.pause(0.1)
                    wear = app.screen.query_one(ThrusterPanel).wear
                    assert wear is not None and wear.lifetime  # the vehicle's RLY_OPS_* were read
                    p_en = RELAY_NAMES.index("P_EN")
                    assert wear.counts[p_en] >= 4 and wear.per_min[p_en] > 0
                    assert banner.has_class("-warn") and "RELAY WEAR" in banner.text
                    snap = app.screen.last_snapshot
                    assert any("RELAY WEAR" in line.text for line in snap.messages)  # logged once, in red
                    text = "\n".join(
                        "".join(seg.text for seg in strip) for strip in app.screen._compositor.render_strips()
                    )
                    assert "relay ops (lifetime)" in text and "RELAY WEAR" in text

            asyncio.run(scenario())
        finally:
            link.close()


def test_replay_and_diagnose_report_the_relay_wear_of_a_recorded_flight(tmp_path):
    import subprocess
    import sys

    from rov_hil.sim.manoeuvres import fly_manoeuvre

    tlog = tmp_path / "hold.tlog"
    r = fly_manoeuvre("heading_hold", load_vehicle(), seed=5, current_east_m_s=0.1, out=tlog)
    replay = subprocess.run(
        [sys.executable, "-m", "rov_hil.cli.main", "replay", str(tlog), "--out", str(tmp_path / "h.rrd")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert replay.returncode == 0, replay.stderr
    lines = replay.stdout.splitlines()
    total = next(line for line in lines if line.startswith("relay operations: "))
    # the flight's own count, now derived from SERVO_OUTPUT_RAW alone
    assert int(total.split()[2]) == sum(r.wear.ops.values())
    assert any(line.strip().startswith("P_EN") and "/min" in line and "life" in line for line in lines)
    assert any(line.startswith("shortest projected relay life: ") for line in lines)
    # hil diagnose on a short programme flight: its report carries the same count as the model's relays
    from rov_hil.model.programmes import programme
    from rov_hil.sim.simflight import fly

    seen = {}
    short = tmp_path / "steps.tlog"
    fly(load_vehicle(), programme("steps").levels_at, 20.0, short, observer=lambda sim: seen.update(sim=sim))
    out = tmp_path / "diag"
    diag = subprocess.run(
        [sys.executable, "-m", "rov_hil.cli.main", "diagnose", str(short), "--out", str(out), "--no-rrd"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert diag.returncode == 0, diag.stderr
    js = json.loads((out / "report.json").read_text())
    # The log's first SERVO_OUTPUT_RAW already shows the programme's first levels: the switch
    # from rest at t = 0 happened before anything was recorded, so it is not in the log's count.
    first, _ = count_ops([(0, 0, 0), programme("steps").levels_at(0.0)])
    model = seen["sim"].relays.operations
    assert js["relay_wear"]["operations"] == {n: model[n] - first[n] for n in RELAY_NAMES}
    md = (out / "report.md").read_text()
    assert "## Relay wear" in md and "| P_EN |" in md
    assert len(diag.stdout.strip().splitlines()) == 1  # the verdict stays one line
