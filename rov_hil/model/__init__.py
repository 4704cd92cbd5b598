"""The 6-DOF model of AMC ROV-IV (docs/MODEL.md): dynamics, integration, relays, effects,
the vehicle file. Pure physics: imports only rov_hil.core, knows nothing of MAVLink or any UI.

Main names: rates, rk4_step, Simulator, simulate_batch, RelayBank, load_vehicle, Effects.
"""

from rov_hil.core.attitude import euler_from_quaternion, quaternion_from_euler, wrap_pi
from rov_hil.model.dynamics import PlantParams, energy_J, plant_params, rates, stack_params, state_derivative
from rov_hil.model.effects import EFFECT_BOUNDS, EFFECT_PARAMETERS, Effects
from rov_hil.model.integrate import rk4_step, rk4_step_batch, simulate_reference
from rov_hil.model.relays import RelayBank
from rov_hil.model.simulator import DEFAULT_DT_S, SimSnapshot, Simulator, initial_state, simulate_batch
from rov_hil.model.thrusters import ThrustLaw, allocation_matrix, thrust_law
from rov_hil.model.vehicle import Thruster, Vehicle, VehicleFileError, default_vehicle_path, load_vehicle

__all__ = [
    "DEFAULT_DT_S", "EFFECT_BOUNDS", "EFFECT_PARAMETERS", "Effects", "PlantParams", "RelayBank",
    "SimSnapshot", "Simulator", "ThrustLaw", "Thruster", "Vehicle", "VehicleFileError",
    "allocation_matrix", "default_vehicle_path", "energy_J", "euler_from_quaternion",
    "initial_state", "load_vehicle", "plant_params", "quaternion_from_euler", "rates",
    "rk4_step", "rk4_step_batch", "simulate_batch", "simulate_reference", "stack_params",
    "state_derivative", "thrust_law", "wrap_pi",
]
