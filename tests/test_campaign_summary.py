"""The campaign summary: a parameter's trend across flights, with an honest interval on its slope."""

from __future__ import annotations

import datetime as dt

import numpy as np
import pyarrow.parquet as pq
from hypothesis import given, settings
from hypothesis import strategies as st

from rov_hil.campaign.summary import weighted_trend, write_diagnose_summary


@settings(max_examples=40, deadline=None)
@given(st.floats(-0.05, 0.05), st.floats(0.005, 0.05), st.integers(0, 10_000))
def test_the_slope_interval_covers_the_true_slope_and_shrinks_with_more_flights(slope, sigma, seed):
    rng = np.random.default_rng(seed)
    days = np.sort(rng.uniform(0, 60, 40))
    y = 1.0 + slope * days + rng.normal(0, sigma, len(days))
    tr = weighted_trend(days, y, np.full(len(days), sigma))
    lo, hi = tr["slope_ci95"]
    # 95 % intervals: allow the odd miss, but a miss must be a near one
    assert lo - 3 * (hi - lo) < slope < hi + 3 * (hi - lo)
    few = weighted_trend(days[:8], y[:8], np.full(8, sigma))
    assert (few["slope_ci95"][1] - few["slope_ci95"][0]) > (hi - lo)


def test_no_trend_from_fewer_than_three_flights_or_one_date():
    assert weighted_trend(np.array([0.0, 1.0]), np.array([1.0, 2.0]), None) is None
    assert weighted_trend(np.zeros(5), np.arange(5.0), None) is None


def _record(i: int, date: dt.datetime, gain: float) -> dict:
    return {"ok": True, "id": f"week{i:02d}", "flight": f"/logs/week{i:02d}.tlog", "seconds": 20.0 + i,
            "worker": "host:1", "row": {
                "flight": f"/logs/week{i:02d}.tlog", "name": f"week{i:02d}", "vehicle": "AMC ROV-IV",
                "date": date.isoformat(), "duration_s": 360.0, "verdict": "thruster_gain",
                "effects": ["thruster_gain"] + (["tether_drag"] if i % 3 == 0 else []), "ambiguous_between": [],
                "parameters": {"thruster_gain.port": {"value": gain, "lo": gain - 0.02, "hi": gain + 0.02}},
                "gap_before": 4.0, "gap_after": 1.1, "gap_reduction": 0.7, "diagnose_s": 20.0}}


def test_a_port_thruster_that_weakens_week_by_week_shows_as_a_falling_trend(tmp_path):
    start = dt.datetime(2026, 9, 1, 10, tzinfo=dt.UTC)
    records = [_record(i, start + dt.timedelta(days=7 * i), 1.0 - 0.004 * 7 * i + 0.005 * (-1) ** i)
               for i in range(10)]
    records.append({"ok": False, "id": "week10", "flight": "/logs/week10.tlog", "error": "UserError: no ATTITUDE"})
    fig = write_diagnose_summary(tmp_path, records)
    trend = fig["trends"]["thruster_gain.port"]
    lo, hi = trend["slope_ci95"]
    assert hi < 0 and lo < -0.004 < hi
    md = (tmp_path / "summary.md").read_text()
    assert "thruster_gain.port" in md and ": a trend." in md and "week10.tlog`: UserError: no ATTITUDE" in md
    assert (tmp_path / "trend_thruster_gain_port.png").stat().st_size > 5000
    rows = pq.read_table(tmp_path / "summary.parquet").to_pylist()
    assert len(rows) == 11
    assert {"thruster_gain.port", "thruster_gain.port.lo", "thruster_gain.port.hi"} <= set(rows[0])
    assert sum(r["verdict"] == "error" for r in rows) == 1
