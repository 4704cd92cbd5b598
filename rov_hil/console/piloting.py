"""Keyboard piloting: key presses -> a MANUAL_CONTROL demand that ends when the keys stop.

Terminals report key presses (and the auto-repeats of a held key) but never releases. So a
press sets its axis for a short hold time, and every repeat renews it: while a key is held
the terminal's auto-repeat (typically every 30-50 ms, after an initial delay of up to about
0.6 s) keeps the demand up, and within REPEAT_HOLD_S of the last repeat the axis returns to
neutral by itself. The first press of a key holds a little longer (FIRST_HOLD_S) so that the
terminal's initial repeat delay does not make the thruster stutter. The opposite key
reverses at once; all-stop clears every axis at once.

Pure logic with an injected clock: no UI, no link. ArduSub's MANUAL_CONTROL semantics
(ROV-LINK.md): x forward and r yaw in -1000..1000, z vertical 0..1000 with 500 neutral
(above 500 = up), y unused (no sway thruster).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from rov_hil.telemetry import ManualControl

FIRST_HOLD_S = 0.7
REPEAT_HOLD_S = 0.3
GAIN_STEP = 0.1
GAIN_MIN = 0.1
GAIN_MAX = 1.0
DEFAULT_GAIN = 0.5  # as ArduSub's JS_GAIN_DEFAULT; + and - change it

AXES = ("forward", "vertical", "yaw")


@dataclass(frozen=True)
class AxisKey:
    axis: str  # one of AXES
    sign: int  # +1 forward / up / yaw right; -1 back / down / yaw left
    label: str


# key name (as Textual reports it) -> what it does. Two keys per direction: letters and arrows.
AXIS_KEYS: dict[str, AxisKey] = {
    "w": AxisKey("forward", +1, "forward"),
    "up": AxisKey("forward", +1, "forward"),
    "s": AxisKey("forward", -1, "back"),
    "down": AxisKey("forward", -1, "back"),
    "a": AxisKey("yaw", -1, "yaw left (port)"),
    "left": AxisKey("yaw", -1, "yaw left (port)"),
    "d": AxisKey("yaw", +1, "yaw right (starboard)"),
    "right": AxisKey("yaw", +1, "yaw right (starboard)"),
    "r": AxisKey("vertical", +1, "up (ascend)"),
    "pageup": AxisKey("vertical", +1, "up (ascend)"),
    "f": AxisKey("vertical", -1, "down (dive)"),
    "pagedown": AxisKey("vertical", -1, "down (dive)"),
}


@dataclass
class _Axis:
    sign: int = 0
    last_press_s: float = float("-inf")
    hold_s: float = 0.0


@dataclass(frozen=True)
class Demand:
    """The pilot's demand after gain: each axis in -1..1."""

    forward: float = 0.0
    vertical: float = 0.0
    yaw: float = 0.0

    @property
    def neutral(self) -> bool:
        return self.forward == 0 and self.vertical == 0 and self.yaw == 0


class PilotInput:
    """Key presses in, ManualControl out. Thread-safe: keys arrive on the UI thread, the
    link worker reads the demand."""

    def __init__(self, *, gain: float = DEFAULT_GAIN, first_hold_s: float = FIRST_HOLD_S,
                 repeat_hold_s: float = REPEAT_HOLD_S, clock=time.monotonic) -> None:
        if not 0 < repeat_hold_s <= first_hold_s:
            raise ValueError("need 0 < repeat_hold_s <= first_hold_s")
        self.first_hold_s = first_hold_s
        self.repeat_hold_s = repeat_hold_s
        self._clock = clock
        self._lock = threading.Lock()
        self._axes = {name: _Axis() for name in AXES}
        self._gain = _clamp_gain(gain)

    # -- input ----------------------------------------------------------------------------

    def press(self, key: str, now_s: float | None = None) -> bool:
        """A key press (or a terminal auto-repeat) of `key`; False when it is not a piloting key."""
        ak = AXIS_KEYS.get(key)
        if ak is None:
            return False
        now = self._clock() if now_s is None else now_s
        with self._lock:
            ax = self._axes[ak.axis]
            active = ax.sign != 0 and now - ax.last_press_s <= ax.hold_s
            if active and ax.sign == ak.sign:
                ax.hold_s = self.repeat_hold_s  # a repeat: the key is being held
            else:
                ax.sign = ak.sign  # a fresh press, or a reversal
                ax.hold_s = self.first_hold_s
            ax.last_press_s = now
        return True

    def all_stop(self) -> None:
        """Every axis to neutral now."""
        with self._lock:
            for ax in self._axes.values():
                ax.sign = 0
                ax.last_press_s = float("-inf")

    def gain_up(self) -> float:
        with self._lock:
            self._gain = _clamp_gain(self._gain + GAIN_STEP)
            return self._gain

    def gain_down(self) -> float:
        with self._lock:
            self._gain = _clamp_gain(self._gain - GAIN_STEP)
            return self._gain

    @property
    def gain(self) -> float:
        return self._gain

    # -- output ---------------------------------------------------------------------------

    def demand(self, now_s: float | None = None) -> Demand:
        now = self._clock() if now_s is None else now_s
        with self._lock:
            vals = {}
            for name, ax in self._axes.items():
                if ax.sign != 0 and now - ax.last_press_s > ax.hold_s:
                    ax.sign = 0  # the key stopped repeating: released
                vals[name] = ax.sign * self._gain
        return Demand(**vals)

    def manual_control(self, now_s: float | None = None, *, buttons: int = 0) -> ManualControl:
        """The MANUAL_CONTROL record for the demand now."""
        return to_manual_control(self.demand(now_s), buttons=buttons)


def to_manual_control(d: Demand, *, buttons: int = 0) -> ManualControl:
    """ArduSub scaling: x, r in -1000..1000; z 0..1000 with 500 neutral, above 500 = up."""
    return ManualControl(
        x=_clip(round(1000 * d.forward), -1000, 1000),
        y=0,
        z=_clip(500 + round(500 * d.vertical), 0, 1000),
        r=_clip(round(1000 * d.yaw), -1000, 1000),
        buttons=buttons,
    )


NEUTRAL = ManualControl(x=0, y=0, z=500, r=0)


def _clip(v: int, lo: int, hi: int) -> int:
    return max(lo, min(hi, int(v)))


def _clamp_gain(g: float) -> float:
    return round(min(GAIN_MAX, max(GAIN_MIN, g)), 2)
