"""Depth and pressure by ROV-LINK.md's fixed rule (rho 1000 kg/m^3, g 9.81 m/s^2).

The rule of the link (SCALED_PRESSURE2 to depth), used by the sensor emulation, the onboard
navigation and the ground station alike.
"""

from __future__ import annotations

from rov_hil.core.jit import jitable

SEA_LEVEL_HPA = 1013.25
RHO_DEPTH_KG_M3 = 1000.0
G_DEPTH_M_S2 = 9.81


@jitable
def depth_from_pressure_m(press_abs_hPa: float) -> float:
    """Depth [m] from absolute pressure by ROV-LINK.md's fixed rule (rho 1000, g 9.81)."""
    return (press_abs_hPa - SEA_LEVEL_HPA) * 100.0 / (RHO_DEPTH_KG_M3 * G_DEPTH_M_S2)


@jitable
def pressure_from_depth_hPa(depth_m: float) -> float:
    """Absolute pressure [hPa] at a depth, inverse of depth_from_pressure_m."""
    return SEA_LEVEL_HPA + depth_m * RHO_DEPTH_KG_M3 * G_DEPTH_M_S2 / 100.0


__all__ = ["G_DEPTH_M_S2", "RHO_DEPTH_KG_M3", "SEA_LEVEL_HPA", "depth_from_pressure_m", "pressure_from_depth_hPa"]
