"""The keyboard and the gamepad flying together: one MANUAL_CONTROL from both.

Per axis, a held key wins over the stick (the keyboard stays the pilot's override: tap S to
back off whatever the stick says); otherwise the stick's proportional demand goes out. The
pilot gain scales both, and the D-pad and +/- change the same gain. The demand is sent as
MANUAL_CONTROL unchanged (ArduSub's scaling, -1000..1000): the firmware turns a partial
demand into relay states through its relay logic, nothing is quantised here.

Lateral (MANUAL_CONTROL y) goes out as ArduSub's would; the AMC ROV-IV has no lateral
thruster and does not act on it.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from rov_hil.console.gamepad.reader import NEUTRAL_STICKS, StickDemand
from rov_hil.console.gamepad.service import Gamepad
from rov_hil.console.piloting import DEFAULT_GAIN, FIRST_HOLD_S, REPEAT_HOLD_S, PilotInput, _clip
from rov_hil.telemetry import ManualControl


@dataclass(frozen=True)
class Demands:
    """What each input asks for now, after the gain, each in -1..1: for the console's panel."""

    keys: tuple[float, float, float, float]  # forward, lateral, vertical, yaw
    sticks: tuple[float, float, float, float]
    sent: tuple[float, float, float, float]


class PadPilot(PilotInput):
    """A PilotInput (the keys) with a gamepad beside it."""

    def __init__(self, gamepad: Gamepad | None, *, gain: float = DEFAULT_GAIN, first_hold_s: float = FIRST_HOLD_S,
                 repeat_hold_s: float = REPEAT_HOLD_S, clock=time.monotonic) -> None:
        super().__init__(gain=gain, first_hold_s=first_hold_s, repeat_hold_s=repeat_hold_s, clock=clock)
        self.gamepad = gamepad
        self._urgent = threading.Event()
        if gamepad is not None:
            previous = gamepad.on_lost

            def lost() -> None:
                self._urgent.set()  # the link thread sends the neutral demand now, not at its next period
                if previous is not None:
                    previous()

            gamepad.on_lost = lost

    def take_urgent(self) -> bool:
        """True once after the pad vanished: send MANUAL_CONTROL now."""
        if self._urgent.is_set():
            self._urgent.clear()
            return True
        return False

    def sticks(self) -> StickDemand:
        return NEUTRAL_STICKS if self.gamepad is None else self.gamepad.demand()

    def all_stop(self) -> None:
        super().all_stop()
        if self.gamepad is not None:
            self.gamepad.require_centre()

    def demands(self, now_s: float | None = None) -> Demands:
        keys = self.demand(now_s)
        s = self.sticks()
        g = self.gain
        k = (keys.forward, 0.0, keys.vertical, keys.yaw)
        st = (g * s.forward, g * s.lateral, g * s.vertical, g * s.yaw)
        sent = tuple(kv if kv != 0 else sv for kv, sv in zip(k, st))
        return Demands(k, st, sent)  # type: ignore[arg-type]

    def manual_control(self, now_s: float | None = None, *, buttons: int = 0) -> ManualControl:
        f, lat, v, y = self.demands(now_s).sent
        return ManualControl(
            x=_clip(round(1000 * f), -1000, 1000),
            y=_clip(round(1000 * lat), -1000, 1000),
            z=_clip(500 + round(500 * v), 0, 1000),
            r=_clip(round(1000 * y), -1000, 1000),
            buttons=buttons,
        )
