"""The diagnosis report's .rrd: every Rerun call of `hil diagnose`.

Each channel is one plot (`channels/NAME`) with up to three series (measured, nominal,
augmented) on the vehicle's clock; with positioning the tracks are also drawn in 3D (NED,
`world/...`). The data come shaped (rov_hil.diagnose.rrd.tracks): this module knows nothing
of how a diagnosis is made.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rov_hil.recording.rerun_cli import disable_analytics

APPLICATION_ID = "rov_hil_diagnose"
TRACK_COLOURS = {"measured": (90, 90, 90), "nominal": (214, 39, 40), "augmented": (31, 119, 180)}


@dataclass(frozen=True)
class DiagnosisTracks:
    """What a diagnosis .rrd shows: channel -> label -> (t_s, values), and label -> 3D strips."""

    recording_id: str
    verdict: str
    channels: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]]
    world: dict[str, list[np.ndarray]] = field(default_factory=dict)


def write_diagnosis_rrd(tracks: DiagnosisTracks, path: str | Path) -> Path:
    """Save the tracks to a .rrd file; the path written."""
    disable_analytics()
    import rerun as rr

    path = Path(path)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=tracks.recording_id)
    rec.save(str(path))
    rec.log("verdict", rr.TextDocument(tracks.verdict), static=True)
    for name, series in tracks.channels.items():
        for label, (t, v) in series.items():
            entity = f"channels/{name}/{label}"
            rec.log(entity, rr.SeriesLines(colors=[TRACK_COLOURS[label]], names=[label]), static=True)
            keep = np.isfinite(t)
            rec.send_columns(entity, indexes=[rr.TimeColumn("vehicle_time", duration=t[keep])],
                             columns=rr.Scalars.columns(scalars=v[keep]))
    if tracks.world:
        for label, strips in tracks.world.items():
            rec.log(f"world/{label}", rr.LineStrips3D(strips, colors=[TRACK_COLOURS[label]]), static=True)
        rec.log("world", rr.ViewCoordinates.FRD, static=True)
    rec.flush()
    rec.disconnect()
    return path
