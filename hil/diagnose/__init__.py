"""The model-gap workflow (`hil diagnose`): find where model and flight disagree, name the
missing effect, add it, show the gap shrink. May import hil.core, hil.telemetry, hil.model,
hil.link (the flight-log reader), hil.sim and groundstation.recording (the report's .rrd).

Main names: workflow.diagnose, report.write_report; fits in fit.py (lm.py, replays.py, intervals.py).
"""
