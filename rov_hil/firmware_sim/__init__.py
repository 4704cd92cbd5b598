"""The emulated firmware of AMC ROV-IV's Arduino/IMU board, as a separate OS process.

`python -m rov_hil.firmware_sim --port DEVICE` speaks docs/ROV-LINK.md on a serial device: it runs the
6-DOF model in real time (or --speed X faster), drives the relay bank from MANUAL_CONTROL,
emulates the sensors, paces its UART to the baud rate, and implements arming, modes, the
parameter protocol and both failsafes. May import rov_hil.core, rov_hil.telemetry, rov_hil.model,
rov_hil.control, rov_hil.link and rov_hil.sim. Main names: board.Board (state machine), uart (line model),
board_params and params (the parameter table), pilot, failsafe, runner (main loop).
"""
