"""The Rerun recordings: the one room that makes Rerun calls, for the console's flight
recording (recorder, files) and the diagnosis report's tracks (diagnosis).
May import rov_hil.core, rov_hil.telemetry, rov_hil.link's records and the vehicle file
(rov_hil.model.vehicle, for geometry); never the model's dynamics, the console or the diagnosis.

Main names: Recorder, open_recorder, recorder_for_run, rrd_path_for, rerun_cli.


A Recorder consumes telemetry records (or Frames) and logs them on an injected
rr.RecordingStream:

- timeline "vehicle_time": the vehicle's own clock (time_boot_ms / time_usec), made
  monotonic across reboots and the 32-bit wrap of SERVO_OUTPUT_RAW.time_usec;
- static scene, logged once: world axes NED (RIGHT_HAND_Z_DOWN), the body axes FRD, the
  vehicle's box at its real dimensions, the series styles, a default blueprint;
- world/vehicle: a complete Transform3D (translation and quaternion) for every ATTITUDE:
  north/east from the latest LOCAL_POSITION_NED, down from the latest SCALED_PRESSURE2
  depth (the better depth sensor), else LOCAL_POSITION_NED's z; without any positioning
  the vehicle stays at north = east = 0;
- world/vehicle/thrusters: one arrow per thruster, along its direction, as long as its
  nominal force (relay level x supply voltage through the vehicle file's thrust constants);
- world/trajectory/NNNN: the track, in 30 s segments (each segment re-sent while it grows
  with a live viewer, sent once when it closes to a file);
- plots/...: depth, heading, roll/pitch, relay states, supply, the pilot's demand; log: text.
  For another vehicle's log (OtherVehicle: an ArduSub ROV, say) plots/outputs holds its
  SERVO_OUTPUT_RAW pulse widths instead, and no relay, thrust arrow or hull of the vehicle
  file is drawn.

Frames are queued, then folded in and sent as columns (send_columns) every 2 s (five
times a second with a live viewer): much cheaper than one log call per message. With
threaded=True (what a run uses) the folding happens on the recorder's own thread, so the
link loop only appends to a list: at 20x a fold of 2 s of frames takes tens of ms, which
on the link thread was a stall the pilot failsafe could see. A live viewer lags <= 0.2 s.
The recorder reads the vehicle FILE for static geometry only; it never runs the model.
"""

from rov_hil.core.attitude import quaternion_xyzw
from rov_hil.core.vehicle_clock import VehicleClock
from rov_hil.recording.files import (
    open_recorder,
    open_stream,
    recorder_for_run,
    rrd_path_for,
)
from rov_hil.recording.recorder import OtherVehicle, Recorder
from rov_hil.recording.rerun_cli import disable_analytics, rerun_cli
from rov_hil.recording.scene import TIMELINE, default_blueprint

__all__ = [
    "TIMELINE",
    "OtherVehicle",
    "Recorder",
    "VehicleClock",
    "default_blueprint",
    "disable_analytics",
    "open_recorder",
    "open_stream",
    "quaternion_xyzw",
    "recorder_for_run",
    "rerun_cli",
    "rrd_path_for",
]
