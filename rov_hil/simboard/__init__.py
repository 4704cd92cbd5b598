"""The emulated reference board: simavr runs the firmware's compiled image (firmware/build/rov.elf)
on an ATmega2560 with its UART on a pty, its relay pins watched and its I2C sensors fed from
the model. The C emulator is simboard/src (built into simboard/build/simboard); this package
launches it (SimBoard, board_link) and reads its pins (rov_hil.simboard.relays)."""

from rov_hil.simboard.board import BoardRecord, SimBoard, board_link
from rov_hil.simboard.build import ensure_built
from rov_hil.simboard.relays import PinEvent, check_contacts, levels_from_pins

__all__ = ["BoardRecord", "PinEvent", "SimBoard", "board_link", "check_contacts", "ensure_built", "levels_from_pins"]
