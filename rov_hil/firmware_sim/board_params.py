"""The emulated board's parameter table: failsafes, relay logic, the simulated plant and its
sensor noise (names, defaults, ranges and meanings; ParamTable enforces them)."""

from __future__ import annotations

from rov_hil.core.wear import OPS_PARAMS
from rov_hil.firmware_sim.autopilot import autopilot_param_specs
from rov_hil.firmware_sim.params import ParamSpec
from rov_hil.model import Vehicle
from rov_hil.model.relays import cycle_for_budget
from rov_hil.sim.sensors import SensorNoise


def param_specs(vehicle: Vehicle, speed: float, hil_sensors: bool) -> list[ParamSpec]:
    n = SensorNoise()
    specs = [
        ParamSpec("FS_GCS_ENABLE", 1, 0, 1, "GCS heartbeat failsafe: 0 off, 1 disarm", integer=True),
        ParamSpec("FS_GCS_TIMEOUT", 5.0, 0.5, 120.0, "seconds without GCS heartbeat before the GCS failsafe"),
        ParamSpec("FS_PILOT_INPUT", 1, 0, 1, "pilot input failsafe: 0 off, 1 neutral and disarm", integer=True),
        ParamSpec("FS_PILOT_TIMEOUT", 3.0, 0.1, 60.0, "seconds without MANUAL_CONTROL (MANUAL, armed)"),
        ParamSpec("RELAY_MODE", 0, 0, 1, "demand to relay: 0 time-proportioning (a shared cycle, with memory), "
                  "1 threshold", integer=True),
        ParamSpec("RELAY_DWELL_S", vehicle.min_dwell_s, 0.0, max(5.0, vehicle.min_dwell_s),
                  "minimum time between two switchings of one relay [s]"),
        ParamSpec("RELAY_ON_THR", 0.5, 0.01, 1.0, "threshold mode: |demand| that switches a relay on"),
        ParamSpec("RELAY_OFF_THR", 0.25, 0.0, 1.0, "threshold mode: |demand| below which it switches off"),
        ParamSpec("RELAY_CYCLE_S", min(10.0, cycle_for_budget(vehicle.relay_budget, vehicle.min_dwell_s)), 0.01, 10.0,
                  "time-proportioning cycle [s] (default: from the vehicle's switching budget)"),
        # Lifetime operations of each physical relay (ENABLE / REVERSE per thruster), kept
        # across power cycles; the console reads them. Read-only: the board counts.
        *(ParamSpec(name, 0.0, 0.0, 1e9, f"lifetime operations of relay {name[8:]}", integer=True, read_only=True)
          for name in OPS_PARAMS),
        ParamSpec("SIM_SPEED", speed, 0.01, max(1000.0, speed), "vehicle clock / wall clock"),
        *autopilot_param_specs(vehicle.relay_budget),
    ]
    if hil_sensors:
        specs.append(ParamSpec("AHRS_TAU_S", 0.5, 0.01, 60.0, "attitude filter time constant [s]"))
        return specs
    specs += [
        ParamSpec("SIM_SUPPLY_V", vehicle.supply_V, 0.0, max(60.0, vehicle.supply_V), "thruster supply [V]"),
        ParamSpec("SIM_THR_K", vehicle.k_N_per_V, 0.0, max(5.0, vehicle.k_N_per_V), "thrust per volt [N/V]"),
        ParamSpec("SIM_THR_DEADBAND", vehicle.deadband_V, 0.0, max(60.0, vehicle.deadband_V),
                  "no thrust below this voltage [V]"),
        ParamSpec("SIM_BUOYANCY_N", vehicle.buoyancy_N, 0.0, max(1000.0, vehicle.buoyancy_N), "buoyancy [N]"),
        ParamSpec("SIM_SW_DELAY_S", vehicle.switch_delay_s, 0.0, max(1.0, vehicle.switch_delay_s),
                  "relay contact delay [s]"),
        ParamSpec("SENS_ACC_NSE", n.accel_m_s2, 0.0, 10.0, "accelerometer noise sigma [m/s^2]"),
        ParamSpec("SENS_GYR_NSE", n.gyro_rad_s, 0.0, 1.0, "gyro noise sigma [rad/s]"),
        ParamSpec("SENS_MAG_NSE", n.mag_gauss, 0.0, 1.0, "magnetometer noise sigma [gauss]"),
        ParamSpec("SENS_ATT_NSE", n.attitude_rad, 0.0, 1.0, "attitude noise sigma [rad]"),
        ParamSpec("SENS_PRS_NSE", n.pressure_hPa, 0.0, 100.0, "pressure noise sigma [hPa]"),
        ParamSpec("SENS_POS_NSE", n.position_m, 0.0, 10.0, "position fix noise sigma [m]"),
        ParamSpec("SENS_VEL_NSE", n.velocity_m_s, 0.0, 10.0, "velocity noise sigma [m/s]"),
        ParamSpec("SENS_VOLT_NSE", n.voltage_V, 0.0, 5.0, "supply voltage noise sigma [V]"),
    ]
    fx = vehicle.effects
    for axis, key in (("X", "p_rad_s"), ("Y", "q_rad_s"), ("Z", "r_rad_s")):
        specs.append(ParamSpec(f"SENS_GYRB_{axis}", fx.get("gyro_bias", key), -1.0, 1.0, f"gyro bias {axis} [rad/s]"))
    return specs


NOISE_FIELDS = {
    "SENS_ACC_NSE": "accel_m_s2", "SENS_GYR_NSE": "gyro_rad_s", "SENS_MAG_NSE": "mag_gauss",
    "SENS_ATT_NSE": "attitude_rad", "SENS_PRS_NSE": "pressure_hPa", "SENS_POS_NSE": "position_m",
    "SENS_VEL_NSE": "velocity_m_s", "SENS_VOLT_NSE": "voltage_V",
}


