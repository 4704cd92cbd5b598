"""Onboard control for a relay-driven vehicle: PID laws, guidance, missions, the autopilot.

Pure logic on measurements (what the board's sensors say, never the model's truth); its
output is continuous demands in [-1, 1] that the relay bank quantises. May import rov_hil.core
and rov_hil.telemetry. Main names: autopilot.OnboardAutopilot, pid.Pid, mission.Mission.
"""
