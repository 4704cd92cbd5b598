"""The link room: serial port or network -> MAVLink frames -> typed records, and back; the .tlog.

frame_codec is the only module of the project that imports pymavlink (and holds the one
record registry), serial_port the only one that imports pyserial; everything else here
speaks rov_hil.telemetry records.
May import rov_hil.core, rov_hil.telemetry, rov_hil.errors and rov_hil.control.mission (mission records).

Main names: vehicle_link.VehicleLink, frame_codec.{Codec, FrameParser}, serial_port.SerialPort,
network.{parse_endpoint, UdpForward}, tlog.{TlogWriter, read_tlog, TlogReading},
flightlog.read_flight, log_sources, pty_pair, mission_protocol, signing.
"""
