"""The model-gap workflow (`hil diagnose`): find where model and flight disagree, name the
missing effect, add it, show the gap shrink. May import rov_hil.core, rov_hil.telemetry, rov_hil.model,
rov_hil.link (the flight-log reader), rov_hil.sim and rov_hil.recording (the report's .rrd).

Main names: workflow.diagnose, report.write_report; fits in fit.py (lm.py, replays.py, intervals.py).
"""
