"""Thousands of vehicles flown side by side for a sweep: the survey and the open-loop programmes.

The survey is what `hil sim --manoeuvre survey` flies, N at a time (rov_hil.sim.batch.fly_task):
the onboard law of rov_hil.law (AUTO's guidance with the timed steering, the synchronous relay
bank with its switching budget and token bucket, the vertical sigma-delta, the depth and
heading laws), fed by the sensor suite with each vehicle's own noise stream at the telemetry
plan's rates, over the vehicle's thrust law, lag and RK4. A sample of a sweep with a given
vehicle, current and seed reports the metrics `hil sim --seed` reports for it.

Open-loop programmes are relay levels against time, forced on each vehicle's relay bank as a
replayed log is, so contacts follow after the switch delay (rov_hil.sim.batch.fly_programmes).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rov_hil.control.autopilot import AutopilotParams
from rov_hil.control.mission import Mission
from rov_hil.model.programmes import Programme
from rov_hil.model.simulator import DEFAULT_DT_S
from rov_hil.model.vehicle import Vehicle
from rov_hil.sim.batch import fly_programmes, fly_task


@dataclass
class SurveyBatchResult:
    """Per-vehicle survey metrics, as `hil sim --manoeuvre survey` measures one survey."""

    cross_track_rmse_m: np.ndarray
    max_cross_track_m: np.ndarray
    depth_rmse_m: np.ndarray
    survey_time_s: np.ndarray  # inf where the survey did not finish
    finished: np.ndarray
    relay_switches_per_min: np.ndarray  # operations of all six relays per minute (hil sim's "relay switches")
    simulated_s: np.ndarray
    vehicle_steps: int


def fly_survey_batch(
    vehicles: Sequence[Vehicle],
    params: Sequence[AutopilotParams],
    mission: Mission,
    duration_s: float = 240.0,
    dt_s: float = DEFAULT_DT_S,
    seeds: Sequence[int] | None = None,
    kernel: str = "auto",
) -> SurveyBatchResult:
    """Fly the lawnmower `mission` in AUTO with N vehicles / autopilot settings at once, vehicle
    j with noise seed seeds[j] (default j). Vehicles that finish leave the batch (their
    metrics are complete), so a batch costs what its slowest vehicle flies. kernel: "auto"
    (compiled where numba is installed), "compiled" insists on numba."""
    n = len(vehicles)
    if len(params) != n:
        raise ValueError(f"{len(params)} controller settings for {n} vehicles")
    seeds = list(range(n)) if seeds is None else [int(s) for s in seeds]
    r = fly_task("survey", list(vehicles), list(params), seeds=seeds, mission=mission, duration_s=duration_s,
                 dt_s=dt_s, kernel=kernel)
    survey_t = r.metric("survey time")
    finished = np.isfinite(survey_t)
    return SurveyBatchResult(
        r.metric("cross-track RMSE"),
        r.metric("maximum cross-track error"),
        r.metric("depth RMSE"),
        survey_t,
        finished,
        r.metric("relay switches"),
        np.where(finished, survey_t, duration_s),
        r.vehicle_steps,
    )


@dataclass
class ProgrammeBatchResult:
    distance_m: np.ndarray
    mean_speed_m_s: np.ndarray
    max_depth_m: np.ndarray
    final_yaw_deg: np.ndarray
    final_depth_m: np.ndarray
    final_north_m: np.ndarray
    final_east_m: np.ndarray
    simulated_s: np.ndarray
    vehicle_steps: int


def fly_programme_batch(
    vehicles: Sequence[Vehicle],
    programmes: Sequence[Programme],
    duration_s: float,
    dt_s: float = DEFAULT_DT_S,
    start_depth_m: float = 1.0,
) -> ProgrammeBatchResult:
    """Fly open-loop relay programmes (one per vehicle, e.g. differently seeded prbs)."""
    r = fly_programmes(vehicles, programmes, duration_s, dt_s=dt_s, start_depth_m=start_depth_m)
    x = r.final_state
    qw, qx, qy, qz = x[3], x[4], x[5], x[6]
    yaw = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    sim = np.full(len(vehicles), r.simulated_s)
    return ProgrammeBatchResult(
        r.distance_m,
        r.distance_m / max(r.simulated_s, 1e-9),
        r.max_depth_m,
        np.degrees(yaw),
        x[2].copy(),
        x[0].copy(),
        x[1].copy(),
        sim,
        r.vehicle_steps,
    )


__all__ = ["ProgrammeBatchResult", "SurveyBatchResult", "fly_programme_batch", "fly_survey_batch"]
