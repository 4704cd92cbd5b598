"""The onboard autopilot: ArduSub's modes on a vehicle whose thrusters are relays.

Inputs are what the board measures (NavState) and what the pilot asks (PilotInput); the
output is three continuous demands (port, starboard, vertical) in [-1, 1] for the relay
bank. Positive vertical demand pushes the vehicle down (ROV-LINK.md sign convention).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rov_hil.control.mission import Mission
from rov_hil.control.pid import Pid, PidGains
from rov_hil.control.steering import SteeringParams, TimedSteering
from rov_hil.core.parameters import autopilot_parameters

MAX_SURGE_M_S = 0.78  # steady speed at full relay thrust (MODEL.md)


def wrap(angle_rad: float) -> float:
    """Wrap to [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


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
    steer_band_rad: float = 0.035
    steer_lead_s: float = 0.2
    steer_gap_s: float = 0.576  # for_budget(RelayBudget()): 1.6 / (100000 / (10 h x 3600 s))
    steer_surge_cycle_s: float = 10.8  # for_budget(RelayBudget())
    steer_turn_rad: float = 0.25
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
        return SteeringParams(band_rad=self.steer_band_rad, lead_s=self.steer_lead_s, min_gap_s=self.steer_gap_s,
                              surge_cycle_s=self.steer_surge_cycle_s)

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


def mix(surge: float, yaw: float) -> tuple[float, float]:
    """Differential mixing; yaw keeps its authority when the sum would saturate."""
    surge = max(-1.0, min(1.0, surge))
    yaw = max(-1.0, min(1.0, yaw))
    room = 1.0 - abs(yaw)
    surge = max(-room, min(room, surge))
    return surge + yaw, surge - yaw


class Autopilot:
    """Runs the controller of the active mode; call update() at the control rate."""

    def __init__(self, params: AutopilotParams | None = None) -> None:
        self.params = params or AutopilotParams()
        self._depth = Pid(PidGains(0.0))
        self._heading = Pid(PidGains(0.0))
        self._refresh_gains()
        self.heading_target_rad: float | None = None
        self.depth_target_m: float | None = None
        self.position_target: tuple[float, float] | None = None
        self.guided_yaw_rad: float | None = None
        self.mission: Mission | None = None
        self.guidance = GuidanceStatus()
        self._los_integral = 0.0
        self._drift = 0.0
        self._last_mode: str | None = None
        self._last_t: float | None = None
        self.steering = TimedSteering(self.params.steering_params())

    def _refresh_gains(self) -> None:
        p = self.params
        self._depth.gains = PidGains(p.depth_kp, p.depth_ki, p.depth_kd, 1.0, p.depth_boundary_m, p.depth_deadzone)
        self._heading.gains = PidGains(p.heading_kp, p.heading_ki, p.heading_kd, 1.0, p.heading_boundary_rad,
                                       p.heading_deadzone)
        if hasattr(self, "steering"):
            self.steering.params = p.steering_params()

    def set_parameter(self, name: str, value: float) -> bool:
        ok = self.params.set_parameter(name, value)
        if ok:
            self._refresh_gains()
        return ok

    def set_mission(self, mission: Mission) -> None:
        self.mission = mission
        self.guidance = GuidanceStatus(active_waypoint=0)
        self._los_integral = 0.0

    def set_guided_target(self, north_m: float, east_m: float, depth_m: float, yaw_rad: float | None) -> None:
        self.position_target = (north_m, east_m)
        self.depth_target_m = depth_m
        self.guided_yaw_rad = yaw_rad

    # -- the per-mode laws -----------------------------------------------------------------

    def update(self, mode: str, nav: NavState, pilot: PilotInput) -> tuple[float, float, float]:
        """Demands (port, starboard, vertical) for the mode."""
        if mode != self._last_mode:
            self._enter(mode, nav)
        self._last_mode = mode
        self._last_t = nav.t_s
        if mode == "MANUAL":
            port, stbd = mix(pilot.forward, pilot.yaw)
            return port, stbd, -pilot.vertical
        if mode == "SURFACE":
            up = -1.0 if nav.depth_m > self.params.surface_depth_m else 0.0
            return 0.0, 0.0, up
        if mode == "STABILIZE":
            return (*self._main_pair(nav, pilot.forward, pilot.yaw), -pilot.vertical)
        if mode == "ALT_HOLD":
            return (*self._main_pair(nav, pilot.forward, pilot.yaw), self._depth_demand(nav, pilot.vertical))
        if mode in ("POSHOLD", "GUIDED"):
            return self._goto(nav, pilot)
        if mode == "AUTO":
            return self._auto(nav)
        return 0.0, 0.0, 0.0

    def _main_pair(self, nav: NavState, surge: float, pilot_yaw: float = 0.0,
                   timed: bool | None = None) -> tuple[float, float]:
        """Port and starboard demands that hold the heading target at a surge demand."""
        timed = self.params.steer_timed >= 0.5 if timed is None else timed
        if not timed or abs(pilot_yaw) > 0.05:
            if abs(pilot_yaw) > 0.05:
                self.steering.reset()
            elif self.params.pivot_turn_rad > 0 and self.heading_target_rad is not None:
                error = wrap(self.heading_target_rad - nav.yaw_rad)
                if abs(error) > self.params.pivot_turn_rad:
                    # Far off: pivot on one thruster at full (no reversing relay moves), the
                    # law takes over again within the angle.
                    self._heading.reset()
                    return (1.0, 0.0) if error > 0 else (0.0, 1.0)
            return mix(surge, self._heading_demand(nav, pilot_yaw))
        if self.heading_target_rad is None:
            self.heading_target_rad = nav.yaw_rad
        error = wrap(self.heading_target_rad - nav.yaw_rad)
        if abs(error) > self.params.steer_turn_rad:
            # Far off (a lane end): spin on the spot at full, both thrusters opposed; the
            # timed corrections stop the spin on the new heading.
            self.steering.reset()
            return (1.0, -1.0) if error > 0 else (-1.0, 1.0)
        return self.steering.update(nav.t_s, surge, error, nav.yaw_rate_rad_s)

    def _enter(self, mode: str, nav: NavState) -> None:
        self._depth.reset()
        self._heading.reset()
        self.steering.reset()
        self.heading_target_rad = nav.yaw_rad
        if mode != "GUIDED" or self.depth_target_m is None:
            self.depth_target_m = nav.depth_m
        if mode == "POSHOLD" or (mode == "GUIDED" and self.position_target is None):
            if nav.north_m is not None:
                self.position_target = (nav.north_m, nav.east_m)
                self.guided_yaw_rad = nav.yaw_rad
        if mode == "AUTO" and self.mission is not None:
            self.guidance = GuidanceStatus(active_waypoint=self.guidance.active_waypoint or 0)
            self._los_integral = 0.0

    def _heading_demand(self, nav: NavState, pilot_yaw: float = 0.0) -> float:
        if abs(pilot_yaw) > 0.05:
            # The pilot is turning: follow the stick, and hold wherever they stop.
            self.heading_target_rad = nav.yaw_rad
            self._heading.reset()
            return pilot_yaw
        if self.heading_target_rad is None:
            self.heading_target_rad = nav.yaw_rad
        error = wrap(self.heading_target_rad - nav.yaw_rad)
        return self._heading.update(nav.t_s, error, -nav.yaw_rate_rad_s)

    def _depth_demand(self, nav: NavState, pilot_vertical: float = 0.0) -> float:
        if abs(pilot_vertical) > 0.05:
            self.depth_target_m = nav.depth_m
            self._depth.reset()
            return -pilot_vertical
        if self.depth_target_m is None:
            self.depth_target_m = nav.depth_m
        error = self.depth_target_m - nav.depth_m
        return self._depth.update(nav.t_s, error, -nav.depth_rate_m_s)

    def _drive_to_heading(
        self, nav: NavState, heading_rad: float, speed_demand: float, timed: bool | None = None
    ) -> tuple[float, float]:
        self.heading_target_rad = heading_rad
        err = wrap(heading_rad - nav.yaw_rad)
        timed = self.params.steer_timed >= 0.5 if timed is None else timed
        # Turn on the spot when far off course; drive only when roughly pointed.
        if timed:
            # Full ahead or nothing: a part surge would be rounded to off and on again.
            surge = speed_demand if abs(err) < self.params.steer_turn_rad else 0.0
        else:
            surge = speed_demand * max(0.0, math.cos(err)) ** 4 if abs(err) < math.radians(60) else 0.0
        return self._main_pair(nav, surge, timed=timed)

    def _drift_angle(self, nav: NavState) -> float | None:
        """Low-passed angle between course over ground and heading (None without velocity)."""
        if nav.vn_m_s is None or nav.ve_m_s is None:
            return None
        speed = math.hypot(nav.vn_m_s, nav.ve_m_s)
        # Only while making way: slow or stopped, the ground velocity is mostly the current's
        # and its angle to the heading says nothing about the crab needed at speed.
        if speed > 0.3:
            raw = wrap(math.atan2(nav.ve_m_s, nav.vn_m_s) - nav.yaw_rad)
            raw = max(-0.6, min(0.6, raw))
            a = 0.02 / self.params.drift_filter_s
            self._drift = self._drift + a * wrap(raw - self._drift)
        return self._drift

    def _crab_speed(self) -> float:
        """Lateral current [m/s] the ILOS integral has learnt, at the nominal survey speed."""
        beta = math.atan(self.params.los_integral_gain * self._los_integral / self.params.los_lookahead_m)
        return 0.45 * math.sin(beta)

    def _carry_crab(self, old_alpha: float, a, b) -> None:
        # The integral is a lateral current in the old leg's frame; express it in the new
        # leg's frame so a reversed lane starts with the right crab angle, not from zero.
        cn, ce = -math.sin(old_alpha) * self._crab_speed(), math.cos(old_alpha) * self._crab_speed()
        alpha = math.atan2(b.east_m - a.east_m, b.north_m - a.north_m)
        lateral = -cn * math.sin(alpha) + ce * math.cos(alpha)
        ratio = max(-0.9, min(0.9, lateral / 0.45))
        if self.params.los_integral_gain <= 0:
            self._los_integral = 0.0
            return
        self._los_integral = math.tan(math.asin(ratio)) * self.params.los_lookahead_m / self.params.los_integral_gain

    def _goto(self, nav: NavState, pilot: PilotInput) -> tuple[float, float, float]:
        vertical = self._depth_demand(nav)
        if self.position_target is None or nav.north_m is None:
            return (*mix(pilot.forward, self._heading_demand(nav, pilot.yaw)), vertical)
        dn, de = self.position_target[0] - nav.north_m, self.position_target[1] - nav.east_m
        dist = math.hypot(dn, de)
        if dist > 0.3:
            speed = min(1.0, self.params.pos_kp * dist)
            return (*self._drive_to_heading(nav, math.atan2(de, dn), speed), vertical)
        if self.guided_yaw_rad is not None:
            self.heading_target_rad = self.guided_yaw_rad
        return (*self._main_pair(nav, 0.0), vertical)

    def _auto(self, nav: NavState) -> tuple[float, float, float]:
        m = self.mission
        g = self.guidance
        if m is None or nav.north_m is None:
            return 0.0, 0.0, self._depth_demand(nav)
        if g.finished:
            # Mission complete: hold station on the last waypoint rather than drift away.
            last = m.waypoints[-1]
            self.position_target = (last.north_m, last.east_m)
            self.guided_yaw_rad = None
            return self._goto(nav, PilotInput())
        k = g.active_waypoint or 0
        if k == 0:
            # Reach the first waypoint directly, then follow the legs.
            wp = m.waypoints[0]
            self.depth_target_m = wp.depth_m
            dn, de = wp.north_m - nav.north_m, wp.east_m - nav.east_m
            if math.hypot(dn, de) < wp.acceptance_radius_m:
                g.active_waypoint = 1
                self._los_integral = 0.0
                return self._auto(nav)
            g.cross_track_m = 0.0
            speed = min(1.0, wp.speed_m_s / MAX_SURGE_M_S, self.params.pos_kp * math.hypot(dn, de))
            return (*self._drive_to_heading(nav, math.atan2(de, dn), speed), self._depth_demand(nav))
        a, b = m.waypoints[k - 1], m.waypoints[k]
        self.depth_target_m = b.depth_m
        alpha = math.atan2(b.east_m - a.east_m, b.north_m - a.north_m)
        length = math.hypot(b.east_m - a.east_m, b.north_m - a.north_m)
        rn, re = nav.north_m - a.north_m, nav.east_m - a.east_m
        along = rn * math.cos(alpha) + re * math.sin(alpha)
        cross = -rn * math.sin(alpha) + re * math.cos(alpha)
        g.cross_track_m, g.along_track_m = cross, along
        if along >= length - b.acceptance_radius_m * 0.5:
            if k + 1 >= len(m.waypoints):
                g.finished = True
                return self._auto(nav)
            g.active_waypoint = k + 1
            self._carry_crab(alpha, m.waypoints[k], m.waypoints[k + 1])
            return self._auto(nav)
        # Line-of-sight guidance on the course over ground. A vehicle with no sway thruster
        # can only meet a cross current by crabbing; the crab (drift) angle is measured from
        # the positioning source's ground velocity, filtered, and subtracted from the course
        # the LOS law asks for. With no ground velocity, integral LOS learns it instead.
        delta = self.params.los_lookahead_m
        course = alpha - math.atan(cross / delta)
        drift = self._drift_angle(nav)
        if drift is None:
            sigma = self.params.los_integral_gain
            self._los_integral += 0.02 * delta * cross / (delta * delta + (cross + sigma * self._los_integral) ** 2)
            heading = alpha - math.atan((cross + sigma * self._los_integral) / delta)
        else:
            heading = course - drift
        remaining = length - along
        speed = min(1.0, b.speed_m_s / MAX_SURGE_M_S)
        timed = self.params.auto_steer_timed >= 0.5
        if timed or self.params.auto_full_thrust >= 0.5:
            # Timed steering flies the legs at full thrust: a relay cannot hold part speed
            # without switching, and coasting in a cross current costs cross-track.
            speed = 1.0
        elif remaining < 1.0:
            speed *= max(0.4, remaining)
        return (*self._drive_to_heading(nav, heading, speed, timed), self._depth_demand(nav))
