"""Recorded gamepad streams for the tests: an Xbox-style pad as Linux's xpad driver reports it
(sticks -32768..32767, triggers 0..1023, the D-pad as a hat), with the kernel's codes."""

from __future__ import annotations

from rov_hil.console.gamepad.codes import ABS_CODES as A
from rov_hil.console.gamepad.codes import EV_ABS, EV_KEY, EV_SYN, SYN_REPORT
from rov_hil.console.gamepad.codes import KEY_CODES as K
from rov_hil.console.gamepad.replay import Recording

STICK = (-32768, 32767, 128)
XPAD_KEYS = tuple(K[n] for n in ("BTN_A", "BTN_B", "BTN_X", "BTN_Y", "BTN_TL", "BTN_TR", "BTN_SELECT",
                                  "BTN_START", "BTN_MODE", "BTN_THUMBL", "BTN_THUMBR"))


def xpad_axes(**at_start: int) -> dict[int, tuple[int, int, int, int]]:
    """The pad's axes (min, max, flat, value now); at_start: ABS name -> raw value."""
    axes = {A[n]: STICK + (at_start.get(n, 0),) for n in ("ABS_X", "ABS_Y", "ABS_RX", "ABS_RY")}
    axes.update({A[n]: (0, 1023, 0, at_start.get(n, 0)) for n in ("ABS_Z", "ABS_RZ")})
    axes.update({A[n]: (-1, 1, 0, at_start.get(n, 0)) for n in ("ABS_HAT0X", "ABS_HAT0Y")})
    return axes


def xpad(name: str = "Microsoft X-Box 360 pad", **at_start: int) -> Recording:
    return Recording(name, xpad_axes(**at_start), XPAD_KEYS)


def raw(fraction: float) -> int:
    """A stick deflection (-1..1) as xpad reports it."""
    return max(-32768, min(32767, round(-0.5 + fraction * 32767.5)))


class Script:
    """Builds a recording's events frame by frame: `at(t).abs("ABS_RY", raw(-1)).key("BTN_START", 1).syn()`."""

    def __init__(self, rec: Recording) -> None:
        self.rec = rec
        self.t = 0.0

    def at(self, t_s: float) -> Script:
        self.t = t_s
        return self

    def abs(self, name: str, value: int) -> Script:
        self.rec.events.append((self.t, EV_ABS, A[name], value))
        return self

    def key(self, name: str, value: int) -> Script:
        self.rec.events.append((self.t, EV_KEY, K[name], value))
        return self

    def syn(self) -> Script:
        self.rec.events.append((self.t, EV_SYN, SYN_REPORT, 0))
        return self

    def unplug(self) -> Script:
        self.rec.events.append((self.t, "unplug"))
        return self

    def replug(self) -> Script:
        self.rec.events.append((self.t, "replug"))
        return self
