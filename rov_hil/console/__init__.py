"""The ground station: the pilot console (Textual) and the 3D flight recording (Rerun).

Both consume telemetry records (rov_hil.telemetry) through the Link protocol (rov_hil.link.records);
neither runs the 6-DOF model. May import rov_hil.core, rov_hil.telemetry, rov_hil.link and the vehicle
file (rov_hil.model.vehicle, for geometry).

- state.VehicleState: what the pilot sees, aggregated from records (no UI).
- piloting.PilotInput: key presses -> MANUAL_CONTROL demand that ends when keys stop.
- pump.LinkPump: the link loop (poll, aggregate, record, send) run in a worker thread.
- recording/: the Recorder and the .rrd files, the only Rerun calls of the console side.
- app.build_app / app.run_console: the Textual console.
- replay: a recorded .tlog as a .rrd, or played back through the console.
"""
