"""Where a recording goes: the RecordingStream and its sinks (a .rrd file, a live viewer),
and the recorder a run opens beside its .tlog.
"""

from __future__ import annotations

import sys
from pathlib import Path

import rerun as rr
import rerun.sinks

from rov_hil.recording.recorder import OtherVehicle, Recorder
from rov_hil.recording.rerun_cli import disable_analytics, rerun_cli
from rov_hil.recording.scene import APPLICATION_ID, FLUSH_EVERY_S, LIVE_FLUSH_EVERY_S, default_blueprint
from rov_hil.telemetry import VEHICLE_COMPONENT, VEHICLE_SYSTEM


def open_stream(rrd_path: str | Path | None = None, *, spawn: bool = False,
                recording_name: str | None = None, outputs: bool = False) -> rr.RecordingStream:
    """A RecordingStream saving to rrd_path and/or streaming to a spawned viewer."""
    disable_analytics()
    # Our rows arrive already batched (send_columns): the batcher need not wake often.
    tick = LIVE_FLUSH_EVERY_S if spawn else FLUSH_EVERY_S
    rec = rr.RecordingStream(APPLICATION_ID, batcher_config=rr.ChunkBatcherConfig(flush_tick=tick))
    if recording_name:
        rec.send_recording_name(recording_name)
    bp = default_blueprint(outputs=outputs)
    sinks = []
    if spawn:
        # the viewer bundled beside this Python (the venv's bin need not be on PATH)
        try:
            rr.sinks.spawn(connect=False, executable_path=rerun_cli(), hide_welcome_screen=True, recording=rec)
            sinks.append(rr.GrpcSink())
        except (RuntimeError, OSError) as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            print(f"hil: could not start the Rerun viewer ({first}); recording to the file only", file=sys.stderr)
    if rrd_path is not None:
        Path(rrd_path).parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(str(rrd_path)))
    if sinks:
        rec.set_sinks(*sinks, default_blueprint=bp)
    return rec


def rrd_path_for(tlog_path: str | Path) -> Path:
    """Where a run's .rrd goes by default: beside its .tlog, same stem."""
    return Path(tlog_path).with_suffix(".rrd")


def open_recorder(rrd_path: str | Path | None, *, spawn: bool = False, vehicle=None,
                  name: str | None = None, source: tuple[int, int] | None = None,
                  other: OtherVehicle | None = None) -> Recorder | None:
    """The recorder a run uses: None when neither a file nor a viewer is wanted. name: the
    recording's (default: the file's stem); source: the vehicle's (system, component), when not
    ROV-LINK.md's 1/1; other: see OtherVehicle."""
    if rrd_path is None and not spawn:
        return None
    if name is None and rrd_path is not None:
        name = Path(rrd_path).stem
    system, component = source if source is not None else (VEHICLE_SYSTEM, VEHICLE_COMPONENT)
    recorder = Recorder(open_stream(rrd_path, spawn=spawn, recording_name=name, outputs=other is not None),
                        vehicle=vehicle, vehicle_system=system, vehicle_component=component, other=other,
                        flush_every_s=LIVE_FLUSH_EVERY_S if spawn else FLUSH_EVERY_S, threaded=True)
    recorder.path = Path(rrd_path) if rrd_path is not None else None
    return recorder


def recorder_for_run(tlog_path: str | Path, *, rrd: bool = True, spawn: bool = False, vehicle=None) -> Recorder | None:
    """A run's recorder: the .rrd beside its .tlog (rrd=False: none), and/or a live viewer
    (spawn); None when neither is wanted."""
    return open_recorder(rrd_path_for(tlog_path) if rrd else None, spawn=spawn, vehicle=vehicle)
