"""The console's panels, one widget per module. Each has typed reactive attributes and a
`show(snapshot)` that sets them, rounded to what the panel displays, so a widget repaints
only when what it shows has changed."""

from groundstation.widgets.attitude import AttitudeIndicator
from groundstation.widgets.banner import LinkBanner
from groundstation.widgets.battery import BatteryPanel
from groundstation.widgets.depth import DepthGauge
from groundstation.widgets.gamepad_banner import GamepadBanner
from groundstation.widgets.heading import HeadingTape
from groundstation.widgets.link_health import LinkHealthPanel
from groundstation.widgets.messages import MessageLog
from groundstation.widgets.status import StatusPanel
from groundstation.widgets.sticks import StickPanel
from groundstation.widgets.thrusters import ThrusterPanel
from groundstation.widgets.track import TrackPlot
from groundstation.widgets.velocities import VelocityPanel
from groundstation.widgets.wear_banner import WearBanner

__all__ = [
    "AttitudeIndicator", "BatteryPanel", "DepthGauge", "GamepadBanner", "HeadingTape", "LinkBanner", "LinkHealthPanel",
    "MessageLog", "StatusPanel", "StickPanel", "ThrusterPanel", "TrackPlot", "VelocityPanel", "WearBanner",
]
