"""Load the compiled onboard law before a runner with a clock starts it.

The law (rov_hil.law) is compiled by numba and kept in its on-disk cache; a process loads each
kernel at its first call, which takes about a second (longer when the cache is cold and it
compiles). A runner that keeps a vehicle clock (firmware_sim, the HIL bridge) would lose that
second in its first tick of a mode or its first sensor sample, and the pilot's sticks or the
board's sensor data with it. load_law(vehicle) flies every kernel once, on throwaway objects,
so that the first real tick runs at speed. Without numba it costs nothing.
"""

from __future__ import annotations

from rov_hil.control.autopilot import Autopilot, AutopilotParams, PilotInput
from rov_hil.control.mission import lawnmower
from rov_hil.control.navigation import Navigator
from rov_hil.core.jit import HAVE_NUMBA
from rov_hil.model import Simulator, Vehicle, initial_state
from rov_hil.sim.sensors import SensorSuite

MODES = ("STABILIZE", "ALT_HOLD", "POSHOLD", "GUIDED", "AUTO", "SURFACE", "MANUAL")


def load_law(vehicle: Vehicle) -> None:
    """Call each of the law's compiled entry points once (nothing is kept)."""
    if not HAVE_NUMBA:
        return
    sim = Simulator(vehicle, state=initial_state((0.0, 0.0, 1.0)))
    sim.set_demands([0.5, -0.5, 0.5])
    sim.step()
    sim.set_levels((1, 0, -1)[: len(vehicle.thrusters)])
    sim.step()
    snap = sim.snapshot()
    sensors = SensorSuite(vehicle)
    sensors.attitude(snap, 0)
    sensors.scaled_imu(snap, 0)
    sensors.scaled_pressure2(snap, 0)
    sensors.local_position(snap, 0)
    sensors.supply_mV(12.0)
    sensors.accel_m_s2(snap)  # the raw samples HIL_SENSOR and the emulated board's bus carry
    sensors.gyro_rad_s(snap)
    sensors.mag_gauss(snap)
    sensors.depth_m(snap)
    nav = Navigator()
    nav.attitude(0.0, 0.0)
    nav.depth(0.0, 1.0)
    nav.position(0.0, 0.0, 0.0, 0.0)
    ap = Autopilot(AutopilotParams.for_budget(vehicle.relay_budget))
    ap.set_mission(lawnmower(lanes=2, lane_length_m=2.0, lane_spacing_m=1.0, depth_m=1.0, speed_m_s=0.4))
    for mode in MODES:
        ap.update(mode, nav.state(0.02), PilotInput())


__all__ = ["load_law"]
