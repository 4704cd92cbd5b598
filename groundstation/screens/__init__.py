"""The console's screens: the main flight screen, the help screen, the arm/disarm confirmation."""

from groundstation.screens.confirm import ConfirmScreen
from groundstation.screens.help import HelpScreen
from groundstation.screens.main import MainScreen

__all__ = ["ConfirmScreen", "HelpScreen", "MainScreen"]
