"""The onboard autopilot of one vehicle: its parameters, its records, and the mode laws of
rov_hil.law.autopilot (ArduSub's modes on a vehicle whose thrusters are relays).

Inputs are what the board measures (NavState) and what the pilot asks (PilotInput); the
output is three continuous demands (port, starboard, vertical) in [-1, 1] for the relay
bank. Positive vertical demand pushes the vehicle down (ROV-LINK.md sign convention).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import astuple, dataclass, fields

import numpy as np

from rov_hil.control.mission import Mission
from rov_hil.control.steering import SteeringParams
from rov_hil.core.floats import wrap
from rov_hil.core.parameters import autopilot_parameters
from rov_hil.law import autopilot as law
from rov_hil.law.autopilot import MAX_SURGE_M_S, mix
from rov_hil.law.navigation import Nav


@dataclass(frozen=True)
class NavState:
    """The board's navigation estimate (from its sensors, not the model's truth)."""

    t_s: float
    depth_m: float
    depth_rate_m_s: float
    yaw_rad: float
    yaw_rate_rad_s: float
    north_m: float | None = None
    east_m: float | None = None
    vn_m_s: float | None = None  # velocity over ground, from the positioning source
    ve_m_s: float | None = None


@dataclass(frozen=True)
class PilotInput:
    """Stick demands in [-1, 1]: forward, yaw (positive turns to starboard), vertical (positive up)."""

    forward: float = 0.0
    yaw: float = 0.0
    vertical: float = 0.0


@dataclass
class AutopilotParams:
    """Gains and limits; each is a parameter of the parameter protocol (name = field upper-cased)."""

    depth_kp: float = 4.0
    depth_ki: float = 0.0
    depth_kd: float = 3.0
    depth_boundary_m: float = 0.02
    heading_kp: float = 4.0
    heading_ki: float = 0.0
    # The rate term is kept small: on AUTO's legs the PD drives the main pair through the
    # relay bank's 1.2 s shared cycle, and each pulse kicks the yaw rate (one thruster turns
    # AMC ROV-IV at 4.4 rad/s^2); at 0.6 the law answered its own pulses' rate ripple with a
    # pulse on the other side, two pulses a cycle where one does. At 0.3 the survey tracks as
    # well (0.127 m RMS, 10 seeds) on a quarter fewer operations (223/min against 289, worst
    # seed 230 against 302): bench/RESULTS.md, relay wear.
    heading_kd: float = 0.3
    heading_boundary_rad: float = 0.015
    pos_kp: float = 0.8
    los_lookahead_m: float = 1.5
    los_integral_gain: float = 0.25
    drift_filter_s: float = 1.0
    depth_deadzone: float = 0.08
    heading_deadzone: float = 0.04
    surface_depth_m: float = 0.1
    # Steering of the main pair: 1 = timed corrections and surge rounded with memory (few
    # relay operations, rov_hil.control.steering), 0 = PD through the relay bank's
    # time-proportioning (tighter heading, many operations). The budget sizes the rest.
    steer_timed: float = 1.0
    auto_steer_timed: float = 0.0  # the same choice for AUTO's legs (0: measured better, see README)
    auto_full_thrust: float = 1.0  # AUTO's legs at full thrust (relays hold part speed only by switching)
    auto_slow_m: float = 1.0  # not at full thrust: AUTO slows over this distance before each leg's end
    steer_band_rad: float = 0.035
    steer_lead_s: float = 0.2
    steer_gap_s: float = 0.576  # for_budget(RelayBudget()): 1.6 / (100000 / (10 h x 3600 s))
    steer_surge_cycle_s: float = 10.8  # for_budget(RelayBudget())
    steer_turn_rad: float = 0.25
    steer_trim: float = 0.0  # share of the surge the stronger main thruster is held off (rov_hil.law.steering)
    steer_trim_ki: float = 0.0  # the trim learnt from the heading error while surging (0: fixed)
    steer_trim_kp: float = 0.0  # the trim's share per rad of heading error while surging (0: none)
    pivot_turn_rad: float = 0.0  # PD steering: beyond this heading error pivot on one thruster (0: never)

    @classmethod
    def for_budget(cls, budget, **overrides) -> AutopilotParams:
        """Defaults sized from a switching budget (rov_hil.core.wear.RelayBudget).

        Each timed correction costs one ENABLE relay two operations and they alternate
        between the two main relays; spacing them 1.5 / (allowed operations per second of
        one relay) leaves a third of the budget for turns and mode changes. Rounding the
        surge costs each main relay two operations per cycle, given a fifteenth of the
        allowed rate (a long cycle: surging on and off is cheap in heading, dear in
        operations).
        """
        allowed_per_s = budget.enable_per_min / 60.0
        gap = 1.6 / allowed_per_s
        surge_cycle = min(120.0, max(0.2, 2.0 / (allowed_per_s / 15.0)))
        return cls(**{"steer_gap_s": min(30.0, gap), "steer_surge_cycle_s": surge_cycle, **overrides})

    def steering_params(self) -> SteeringParams:
        return law.steering_params(self)

    def as_parameters(self) -> dict[str, float]:
        """Parameter-protocol view: MAVLink id (<= 16 chars) -> value."""
        return {pid: float(getattr(self, name)) for name, (pid, _, _) in PARAMETERS.items()}

    def set_parameter(self, param_id: str, value: float) -> bool:
        """Set by MAVLink parameter id; False if not ours. ValueError (one line) if out of range."""
        for name, (pid, lo, hi) in PARAMETERS.items():
            if pid == param_id:
                if not (math.isfinite(value) and lo <= value <= hi):
                    raise ValueError(f"{param_id} must be in [{lo}, {hi}], got {value}")
                setattr(self, name, float(value))
                return True
        return False


# field -> (MAVLink parameter id, lowest, highest accepted value), from the vehicle's parameter table
PARAMETERS: dict[str, tuple[str, float, float]] = autopilot_parameters()


@dataclass
class GuidanceStatus:
    """What the console shows of a mission: the active waypoint and the cross-track error."""

    active_waypoint: int | None = None
    cross_track_m: float = 0.0
    along_track_m: float = 0.0
    finished: bool = False


PARAMS_DTYPE = np.dtype([(f.name, "f8") for f in fields(AutopilotParams)])
NO_MISSION = np.zeros((0, 5))


def params_records(params: Sequence[AutopilotParams]) -> np.ndarray:
    """The law's parameter records, one per vehicle (rov_hil.law.autopilot reads them by name)."""
    return np.array([astuple(p) for p in params], dtype=PARAMS_DTYPE)


def mission_rows(mission: Mission | None) -> np.ndarray:
    """A mission as the law's waypoint rows (north, east, depth, speed, acceptance radius)."""
    if mission is None:
        return NO_MISSION
    return np.array([(w.north_m, w.east_m, w.depth_m, w.speed_m_s, w.acceptance_radius_m) for w in mission.waypoints],
                    dtype=float)


def nav_tuple(nav: NavState) -> Nav:
    """A NavState as the law reads it (NaN where a source has not been heard)."""
    def known(v: float | None) -> float:
        return math.nan if v is None else float(v)

    return Nav(float(nav.t_s), float(nav.depth_m), float(nav.depth_rate_m_s), float(nav.yaw_rad),
               float(nav.yaw_rate_rad_s), known(nav.north_m), known(nav.east_m), known(nav.vn_m_s), known(nav.ve_m_s))


def _known(v: float) -> float | None:
    return None if math.isnan(v) else float(v)


class Autopilot:
    """Runs the law of the active mode; call update() at the control rate.

    Set parameters with set_parameter (or give new params): the law reads a copy of them."""

    def __init__(self, params: AutopilotParams | None = None) -> None:
        self._state = law.new_autopilots(1)
        self._v = self._state[0]
        self.params = params or AutopilotParams()
        self.mission: Mission | None = None
        self._wps = NO_MISSION

    @property
    def params(self) -> AutopilotParams:
        return self._params

    @params.setter
    def params(self, value: AutopilotParams) -> None:
        self._params = value
        self._P = params_records([value])

    def set_parameter(self, name: str, value: float) -> bool:
        ok = self.params.set_parameter(name, value)
        if ok:
            self._P = params_records([self.params])
        return ok

    def set_mission(self, mission: Mission) -> None:
        self.mission = mission
        self._wps = mission_rows(mission)
        law.set_mission_of(self._state, 0)

    def set_guided_target(self, north_m: float, east_m: float, depth_m: float, yaw_rad: float | None) -> None:
        self.position_target = (north_m, east_m)
        self.depth_target_m = depth_m
        self.guided_yaw_rad = yaw_rad

    # -- what the law holds -------------------------------------------------------------------

    def _target(name: str, doc: str):
        def get(self) -> float | None:
            return _known(float(self._v[name]))

        def put(self, value: float | None) -> None:
            self._v[name] = math.nan if value is None else value

        return property(get, put, doc=doc)

    heading_target_rad = _target("heading_target_rad", "The heading the laws hold (None: none yet).")
    depth_target_m = _target("depth_target_m", "The depth the laws hold (None: none yet).")
    guided_yaw_rad = _target("guided_yaw_rad", "The heading to hold on a position target (None: as arrived).")
    del _target

    @property
    def position_target(self) -> tuple[float, float] | None:
        north = _known(float(self._v["target_north_m"]))
        return None if north is None else (north, float(self._v["target_east_m"]))

    @position_target.setter
    def position_target(self, value: tuple[float, float] | None) -> None:
        self._v["target_north_m"], self._v["target_east_m"] = (math.nan, math.nan) if value is None else value

    @property
    def guidance(self) -> GuidanceStatus:
        v = self._v
        k = int(v["active_waypoint"])
        return GuidanceStatus(None if k < 0 else k, float(v["cross_track_m"]), float(v["along_track_m"]),
                              bool(v["finished"]))

    # -- the per-mode laws -----------------------------------------------------------------

    def update(self, mode: str, nav: NavState, pilot: PilotInput) -> tuple[float, float, float]:
        """Demands (port, starboard, vertical) for the mode."""
        port, stbd, vertical = law.update_of(
            self._state, 0, self._P, law.MODE_IDS.get(mode, law.NO_LAW), nav_tuple(nav),
            law.Pilot(float(pilot.forward), float(pilot.yaw), float(pilot.vertical)), self._wps)
        return float(port), float(stbd), float(vertical)


__all__ = ["MAX_SURGE_M_S", "PARAMETERS", "Autopilot", "AutopilotParams", "GuidanceStatus", "NavState", "PilotInput",
           "mission_rows", "mix", "nav_tuple", "params_records", "wrap"]
