"""The link room: serial port -> MAVLink frames -> typed records, and back; the .tlog.

mavlink_io is the only module of the project that imports pymavlink and pyserial (and
holds the one record registry); everything else here speaks rov_hil.telemetry records.
May import rov_hil.core, rov_hil.telemetry, rov_hil.errors and rov_hil.control.mission (mission records).

Main names: vehicle_link.VehicleLink, mavlink_io.{Codec, FrameParser, SerialPort,
TlogWriter, read_tlog}, flightlog.read_flight, pty_pair, mission_protocol, signing.
"""
