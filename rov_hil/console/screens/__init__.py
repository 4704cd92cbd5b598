"""The console's screens: the main flight screen, the help screen, the arm/disarm confirmation."""

from rov_hil.console.screens.confirm import ConfirmScreen
from rov_hil.console.screens.help import HelpScreen
from rov_hil.console.screens.main import MainScreen

__all__ = ["ConfirmScreen", "HelpScreen", "MainScreen"]
