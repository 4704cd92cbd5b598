"""The ground station: the pilot console (Textual) and the 3D flight recording (Rerun).

Both consume telemetry records (hil.telemetry) through the Link protocol (hil.link.records);
neither runs the 6-DOF model. May import hil.core, hil.telemetry, hil.link and the vehicle
file (hil.model.vehicle, for geometry).

- state.VehicleState: what the pilot sees, aggregated from records (no UI).
- piloting.PilotInput: key presses -> MANUAL_CONTROL demand that ends when keys stop.
- pump.LinkPump: the link loop (poll, aggregate, record, send) run in a worker thread.
- recording/: the Recorder and the .rrd files, the only Rerun calls of the console side.
- app.build_app / app.run_console: the Textual console.
- replay: a recorded .tlog as a .rrd, or played back through the console.
"""
