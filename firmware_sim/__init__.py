"""The emulated firmware of AMC ROV-IV's Arduino/IMU board, as a separate OS process.

`python -m firmware_sim --port DEVICE` speaks ROV-LINK.md on a serial device: it runs the
6-DOF model in real time (or --speed X faster), drives the relay bank from MANUAL_CONTROL,
emulates the sensors, paces its UART to the baud rate, and implements arming, modes, the
parameter protocol and both failsafes. See board.py (state machine), uart.py (line model),
params.py, failsafe.py and runner.py (main loop).
"""
