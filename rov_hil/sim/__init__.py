"""Simulated flights: the model flown with the vehicle's sensor suite and telemetry plan.

sensors (what the vehicle would report), simflight (`hil sim` flights and replays),
manoeuvres (the named manoeuvre library), scripts (manoeuvres over the live link),
hil_bridge (the model on the PC feeding a real board HIL_SENSOR).
May import rov_hil.core, rov_hil.telemetry, rov_hil.errors, rov_hil.progress, rov_hil.model,
rov_hil.control, rov_hil.link.
"""
