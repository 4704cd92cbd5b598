"""The console shows the active waypoint and the cross-track error of a mission in AUTO."""

from __future__ import annotations

from rov_hil.console.state import VehicleState
from rov_hil.console.widgets.track import TrackPlot
from rov_hil.telemetry import Heartbeat, LocalPositionNed, MissionCurrent, NavControllerOutput, ScaledPressure2


def _auto_state():
    state = VehicleState()
    state.update(Heartbeat(12, 0, 129, 3, 4))  # armed, AUTO
    state.update(ScaledPressure2(1000, 1013.25 + 98.1 * 1.1))
    state.update(LocalPositionNed(1000, 1.0, 0.1, 1.1, 0.4, 0.0, 0.0))
    state.update(MissionCurrent(2, 8))
    state.update(NavControllerOutput(0, 5, 7, 0.125, 0.4))
    return state


def test_auto_snapshot_carries_waypoint_cross_track_and_depth_target():
    snap = _auto_state().snapshot()
    assert (snap.mission_seq, snap.mission_total) == (2, 8)
    assert snap.xtrack_m == 0.125 and snap.wp_dist_m == 7.0
    assert abs(snap.depth_target_m - 1.5) < 0.01


def test_guidance_line_disappears_outside_guided_modes():
    state = _auto_state()
    state.update(Heartbeat(12, 0, 129, 19, 4))  # MANUAL
    snap = state.snapshot()
    assert snap.mission_seq is None and snap.xtrack_m is None


def test_track_panel_renders_the_active_waypoint_and_cross_track():
    widget = TrackPlot()
    widget.show(_auto_state().snapshot())
    assert widget.guidance == "WP 3/8  xtrack +0.12 m  to go 7 m"
