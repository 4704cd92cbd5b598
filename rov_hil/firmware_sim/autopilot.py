"""The onboard autopilot on the emulated board: controllers for every mode but MANUAL, and
the guidance telemetry (MISSION_CURRENT, NAV_CONTROLLER_OUTPUT). The mission it flies comes
from the mission microservice (rov_hil.firmware_sim.missions).

It sees the vehicle only through the messages the board itself reports (attitude,
pressure depth, external position), as an autopilot on the real Arduino would.
"""

from __future__ import annotations

import math

from rov_hil.control.autopilot import Autopilot, AutopilotParams, PilotInput
from rov_hil.control.navigation import Navigator
from rov_hil.telemetry import (
    MODES,
    Attitude,
    ManualControl,
    MissionCurrent,
    NavControllerOutput,
    Record,
    SetPositionTargetLocalNed,
)

CONTROL_PERIOD_S = 0.02  # the autopilot's control rate: 50 Hz, once per ATTITUDE sample
STALE_CONTROL_S = 2.5 * CONTROL_PERIOD_S  # without samples the laws still run this often
GUIDANCE_PERIOD_S = 0.5  # MISSION_CURRENT / NAV_CONTROLLER_OUTPUT at 2 Hz in AUTO and GUIDED
# SET_POSITION_TARGET_LOCAL_NED type_mask bits: position ignored (0x7) and yaw ignored (0x400).
_IGNORE_POSITION = 0x7
_IGNORE_YAW = 0x400


def pilot_input(pilot: ManualControl) -> PilotInput:
    """MANUAL_CONTROL as stick demands (z above 500 = up)."""
    def clamp(v: float) -> float:
        return max(-1.0, min(1.0, v))

    return PilotInput(clamp(pilot.x / 1000.0), clamp(pilot.r / 1000.0), clamp((pilot.z - 500) / 500.0))


class OnboardAutopilot:
    """Attached to a Board: registers the mode controllers and reports the guidance."""

    def __init__(self, board) -> None:
        self.board = board
        # Sized from the vehicle file's switching budget, as `hil sim --manoeuvre` flies it.
        self.autopilot = Autopilot(AutopilotParams.for_budget(board.vehicle.relay_budget))
        self.nav = Navigator()
        self._target_seen: SetPositionTargetLocalNed | None = None
        self._next_guidance_s = 0.0
        self._last_control: tuple[str, float, tuple[float, float, float]] | None = None
        self._samples_seen = 0  # attitude samples observed (the laws' clock)
        self._samples_used = 0  # ... when the laws last ran
        for mode in ("STABILIZE", "ALT_HOLD", "POSHOLD", "GUIDED", "AUTO", "SURFACE"):
            board.register_controller(MODES[mode], self._controller(mode))

    def _controller(self, mode: str):
        def control(board, t_s: float) -> tuple[float, float, float]:
            target = board.position_target
            if target is not None and target is not self._target_seen:
                self._target_seen = target
                north, east, depth = target.x_m, target.y_m, target.z_m
                if target.type_mask & _IGNORE_POSITION:
                    north, east = (self.nav.north_m or 0.0), (self.nav.east_m or 0.0)
                yaw = None if target.type_mask & _IGNORE_YAW else target.yaw_rad
                self.autopilot.set_guided_target(north, east, depth, yaw)
            # The control laws run once per attitude sample (50 Hz on the vehicle clock), in the
            # tick that sample is first seen, as `hil sim --manoeuvre` runs them; between
            # samples the demands hold (recomputing them at the 200 Hz step from the same
            # measurements only adds relay operations). Timed from the samples, not from the
            # previous update, the laws keep the same phase to the sensors whenever a mode
            # starts: counted from the tick a SET_MODE happened to arrive, they ran 0-15 ms
            # behind the samples, by the link's timing, and each live flight was another one.
            fresh = self._samples_seen != self._samples_used
            last = self._last_control
            if (last is not None and last[0] == mode and not fresh
                    and 0.0 <= t_s - last[1] < STALE_CONTROL_S):  # no samples (HIL bridge gone): still run
                return self._last_control[2]
            self._samples_used = self._samples_seen
            demands = self.autopilot.update(mode, self.nav.state(t_s), pilot_input(board.pilot))
            self._last_control = (mode, t_s, demands)
            return demands
        return control

    def observe(self, records: list[Record], t_s: float) -> None:
        """The board's own sensor messages, as the autopilot's navigation inputs."""
        self.nav.observe(records, t_s)
        if any(isinstance(r, Attitude) for r in records):
            self._samples_seen += 1

    def guidance_telemetry(self, t_s: float, mode: int) -> list[Record]:
        """MISSION_CURRENT and NAV_CONTROLLER_OUTPUT while a guided mode runs (2 Hz)."""
        if mode not in (MODES["AUTO"], MODES["GUIDED"], MODES["POSHOLD"]) or t_s < self._next_guidance_s:
            return []
        self._next_guidance_s = t_s + GUIDANCE_PERIOD_S
        ap = self.autopilot
        out: list[Record] = []
        nav = self.nav.state(t_s)
        target = None
        if mode == MODES["AUTO"] and ap.mission is not None:
            seq = ap.guidance.active_waypoint or 0
            out.append(MissionCurrent(min(seq, len(ap.mission.waypoints) - 1), len(ap.mission.waypoints)))
            wp = ap.mission.waypoints[min(seq, len(ap.mission.waypoints) - 1)]
            target = (wp.north_m, wp.east_m)
        elif ap.position_target is not None:
            target = ap.position_target
        if target is not None and nav.north_m is not None:
            dn, de = target[0] - nav.north_m, target[1] - nav.east_m
            bearing = round(math.degrees(math.atan2(de, dn))) % 360
            heading = (
                round(math.degrees(ap.heading_target_rad if ap.heading_target_rad is not None else nav.yaw_rad)) % 360
            )
            depth_err = (ap.depth_target_m - nav.depth_m) if ap.depth_target_m is not None else 0.0
            out.append(
                NavControllerOutput(
                    heading,
                    bearing,
                    min(65535, round(math.hypot(dn, de))),
                    ap.guidance.cross_track_m if mode == MODES["AUTO"] else 0.0,
                    depth_err,
                )
            )
        return out
