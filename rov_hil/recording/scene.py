"""The recording's fixed vocabulary: entity paths, the timeline, series styles, the blueprint.

Every module that makes Rerun calls takes its timeline and entity names from here.
"""

from __future__ import annotations

import rerun.blueprint as rrb

APPLICATION_ID = "rov-hil"
TIMELINE = "vehicle_time"
FLUSH_EVERY_S = 2.0  # wall time, to a file
LIVE_FLUSH_EVERY_S = 0.2  # with a live viewer
# Each entity path costs the SDK a few kB for the life of the stream, so the track is cut
# into few, long segments (120 an hour), not one per few seconds.
SEGMENT_S = 30.0
ARROW_M_PER_N = 0.05  # a 3.7 N thruster draws a 0.19 m arrow

POSE = "world/vehicle"
HULL = "world/vehicle/hull"
THRUSTERS = "world/vehicle/thrusters"
TRAJECTORY = "world/trajectory"
RELAYS = "plots/relays"
OUTPUTS = "plots/outputs"  # another vehicle's SERVO_OUTPUT_RAW pulse widths, in place of relays
SERIES = {
    # entity -> (series names, colours); one row per message, one scalar per series
    "plots/depth": (["depth [m]"], [(30, 144, 255)]),
    "plots/heading": (["heading [deg]"], [(255, 165, 0)]),
    "plots/attitude": (["roll [deg]", "pitch [deg]"], [(220, 20, 60), (50, 205, 50)]),
    RELAYS: (["port", "starboard", "vertical"], [(220, 20, 60), (50, 205, 50), (30, 144, 255)]),
    "plots/supply": (["supply [V]"], [(200, 200, 0)]),
    "plots/pilot": (["forward", "up", "yaw"], [(220, 20, 60), (30, 144, 255), (255, 165, 0)]),
}
THRUSTER_COLOURS = [(220, 20, 60), (50, 205, 50), (30, 144, 255)]



def default_blueprint(*, outputs: bool = False) -> rrb.Blueprint:
    """3D view of the vehicle in NED on the left; time series and the log on the right
    (outputs: another vehicle's pulse widths in place of the relays)."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="vehicle (NED)", origin="world"),
            rrb.Vertical(
                rrb.TimeSeriesView(name="depth", origin="plots/depth"),
                rrb.TimeSeriesView(name="heading", origin="plots/heading"),
                rrb.TimeSeriesView(name="roll and pitch", origin="plots/attitude"),
                rrb.TimeSeriesView(name="outputs [us]", origin=OUTPUTS) if outputs
                else rrb.TimeSeriesView(name="relays", origin=RELAYS),
                rrb.TimeSeriesView(name="pilot demand", origin="plots/pilot"),
                rrb.TextLogView(name="messages", origin="log"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )
