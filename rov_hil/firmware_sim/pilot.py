"""The pilot's MANUAL_CONTROL as thruster demands: ArduSub's MANUAL for a differential relay
vehicle, and the controller signature every flight mode implements."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from rov_hil.law import autopilot as law
from rov_hil.telemetry import ManualControl

if TYPE_CHECKING:
    from rov_hil.firmware_sim.board import Board

Controller = Callable[["Board", float], tuple[float, float, float]]


def clamp(v: float, lo: float = -1.0, hi: float = 1.0) -> float:
    return lo if v < lo else hi if v > hi else v


def manual_demands(pilot: ManualControl) -> tuple[float, float, float]:
    """MANUAL_CONTROL as MANUAL's demands (the onboard law's, rov_hil.law.autopilot)."""
    return law.manual_demands(pilot.x, pilot.r, pilot.z)


def manual_controller(board: Board, t_s: float) -> tuple[float, float, float]:
    return manual_demands(board.pilot)


def neutral_controller(board: Board, t_s: float) -> tuple[float, float, float]:
    return (0.0, 0.0, 0.0)


NEUTRAL_PILOT = ManualControl(0, 0, 500, 0)


