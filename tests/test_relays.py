"""The relay bank: three levels only, mean equals demand, dwell and delay respected."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rov_hil.model import RelayBank

DT = 0.005


def _run(bank, demands_fn, seconds):
    t, history = 0.0, []
    while t < seconds:
        history.append((t, bank.command(t, demands_fn(t)), bank.contacts(t)))
        t += DT
    return history


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-1.5, 1.5) | st.just(float("nan")), min_size=1, max_size=40),
    st.sampled_from(["proportional", "threshold"]),
)
def test_quantiser_never_emits_a_fourth_level(demands, mode):
    bank = RelayBank(3, mode=mode)
    for i, d in enumerate(demands):
        for k in range(10):
            t = (i * 10 + k) * DT
            levels = bank.command(t, (d, -d, d * 0.5))
            assert set(levels) <= {-1, 0, 1}
            assert set(bank.contacts(t)) <= {-1, 0, 1}


@pytest.mark.parametrize("demand", [0.3, -0.3, 0.55, -0.8, 0.05, 1.0, 0.0])
def test_time_proportioning_averages_to_the_demand(demand):
    bank = RelayBank(1, min_dwell_s=0.05, switch_delay_s=0.0)
    history = _run(bank, lambda t: (demand,), 20.0)
    mean = sum(levels[0] for _, levels, _ in history) / len(history)
    assert mean == pytest.approx(demand, abs=0.01)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=2, max_size=10))
def test_no_relay_switches_faster_than_the_minimum_dwell(demands):
    bank = RelayBank(1, min_dwell_s=0.05, switch_delay_s=0.0)
    history = _run(bank, lambda t: (demands[int(t) % len(demands)],), len(demands) * 1.0)
    switch_times = [t for (t, a, _), (_, b, _) in zip(history, history[1:]) if a != b]
    gaps = [b - a for a, b in zip(switch_times, switch_times[1:])]
    assert all(g >= 0.05 - 1e-9 for g in gaps)


def test_contacts_follow_the_command_after_the_switch_delay():
    bank = RelayBank(1, min_dwell_s=0.0, switch_delay_s=0.010)
    bank.force(1.0, (1,))
    assert bank.contacts(1.005) == (0,)
    assert bank.contacts(1.010) == (1,)


def test_threshold_mode_has_hysteresis():
    bank = RelayBank(1, mode="threshold", on_threshold=0.5, off_threshold=0.25, min_dwell_s=0.0)
    assert bank.command(0.0, (0.4,)) == (0,)
    assert bank.command(0.1, (0.6,)) == (1,)
    assert bank.command(0.2, (0.3,)) == (1,)  # inside the band: holds
    assert bank.command(0.3, (0.2,)) == (0,)
    assert bank.command(0.4, (-0.7,)) == (-1,)


def test_saturated_demand_never_chatters():
    bank = RelayBank(1, min_dwell_s=0.05)
    _run(bank, lambda t: (1.0,), 10.0)
    assert bank.switch_count == 1


def test_forcing_a_fourth_level_is_refused():
    with pytest.raises(ValueError, match="-1, 0 or 1"):
        RelayBank(1).force(0.0, (2,))


_BANKS_SCRIPT = """
import sys
from rov_hil.model.relays import RelayBank

def fly(n):
    bank = RelayBank(n, mode="synchronous", min_dwell_s=0.05, switch_delay_s=0.01, cycle_s=1.0)
    out = []
    for i in range(2000):
        out.append(bank.command(i * 0.005, [0.3, -0.6, 0.45][:n]))
        out.append(bank.contacts(i * 0.005))
    return out

sizes = [int(a) for a in sys.argv[1:]]
runs = [fly(n) for n in sizes]
print(repr(runs[-1]))
"""


def test_a_bank_flies_the_same_whatever_size_of_bank_flew_before_it_in_the_process():
    # Banks of every size are one record type (rov_hil.law.relays.BANK_DTYPE): a bank of three
    # channels flown after smaller ones, the law loaded from numba's cache, flies as one alone.
    import subprocess
    import sys

    def run(*sizes):
        proc = subprocess.run([sys.executable, "-c", _BANKS_SCRIPT, *map(str, sizes)], capture_output=True,
                              text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr
        return proc.stdout

    alone = run(3)
    assert alone == run(2, 3) == run(1, 2, 3)
    assert "(-1" in alone or ", -1" in alone  # the bank switched (reverse included)
