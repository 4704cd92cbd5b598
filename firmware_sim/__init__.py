"""The emulated firmware of AMC ROV-IV's Arduino/IMU board, as a separate OS process.

`python -m firmware_sim --port DEVICE` speaks docs/ROV-LINK.md on a serial device: it runs the
6-DOF model in real time (or --speed X faster), drives the relay bank from MANUAL_CONTROL,
emulates the sensors, paces its UART to the baud rate, and implements arming, modes, the
parameter protocol and both failsafes. May import hil.core, hil.telemetry, hil.model,
hil.control, hil.link and hil.sim. Main names: board.Board (state machine), uart (line model),
board_params and params (the parameter table), pilot, failsafe, runner (main loop).
"""
