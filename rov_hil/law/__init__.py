"""The onboard law, written once: what the vehicle's firmware decides, for one vehicle or many.

Compiled functions (numba, or plain Python where it is missing) over per-vehicle state
records; firmware_sim and the Simulator call them with one vehicle, a campaign with ten
thousand. May import rov_hil.core only. Main modules: relays, pid, steering, autopilot,
navigation, sensors, noise.
"""
