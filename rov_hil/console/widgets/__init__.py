"""The console's panels, one widget per module. Each has typed reactive attributes and a
`show(snapshot)` that sets them, rounded to what the panel displays, so a widget repaints
only when what it shows has changed."""

from rov_hil.console.widgets.attitude import AttitudeIndicator
from rov_hil.console.widgets.banner import LinkBanner
from rov_hil.console.widgets.battery import BatteryPanel
from rov_hil.console.widgets.depth import DepthGauge
from rov_hil.console.widgets.gamepad_banner import GamepadBanner
from rov_hil.console.widgets.heading import HeadingTape
from rov_hil.console.widgets.link_health import LinkHealthPanel
from rov_hil.console.widgets.messages import MessageLog
from rov_hil.console.widgets.status import StatusPanel
from rov_hil.console.widgets.sticks import StickPanel
from rov_hil.console.widgets.thrusters import ThrusterPanel
from rov_hil.console.widgets.track import TrackPlot
from rov_hil.console.widgets.velocities import VelocityPanel
from rov_hil.console.widgets.wear_banner import WearBanner

__all__ = [
    "AttitudeIndicator", "BatteryPanel", "DepthGauge", "GamepadBanner", "HeadingTape", "LinkBanner", "LinkHealthPanel",
    "MessageLog", "StatusPanel", "StickPanel", "ThrusterPanel", "TrackPlot", "VelocityPanel", "WearBanner",
]
