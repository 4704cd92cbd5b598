"""Pure, I/O-free helpers every room may import: attitude (quaternions, Euler angles),
the thrust law, relay level <-> servo pulse width, relay wear (operations of the physical
ENABLE / REVERSE relays, the switching budget, projected life), numbers as files hold them.
Imports nothing of the project.

Main names: attitude.quaternion_from_euler, attitude.quaternion_xyzw, thrust.thrust_N,
servo.level_to_servo_us, servo.servo_us_to_level, wear.RelayBudget, wear.transition_ops,
wear.WearReport, wear.WearTracker.
"""
