"""Finding and opening a gamepad through evdev (python-evdev, an optional extra).

python-evdev is imported only here and only when a device is opened, so the console runs
without it; `EVDEV_HINT` says how to get it. A source is anything with the small interface
below: the real device (EvdevSource) or a recorded stream played through a pipe
(rov_hil.console.gamepad.replay.PipeSource), and the service reads both the same way.

    fileno() -> int                 for select()
    read() -> list[(type, code, value)]   BlockingIOError: nothing yet; OSError: the device is gone
    ranges() -> {code: AxisRange}   every absolute axis the device has
    state() -> ({code: value}, {key codes held})   the whole state now (open, SYN_DROPPED)
    close()
"""

from __future__ import annotations

import glob
import importlib.util
import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from rov_hil.console.gamepad.codes import EV_ABS, EV_KEY, GAME_BUTTONS, INPUT_PROP_ACCELEROMETER, abs_name
from rov_hil.console.gamepad.mapping import Mapping
from rov_hil.console.gamepad.reader import AxisRange
from rov_hil.errors import UserError

EVDEV_HINT = "gamepad support needs python-evdev: pip install 'rov-hil[gamepad]' (or pip install evdev)"
INPUT_DIR = "/dev/input"


class GamepadUnavailable(UserError):
    """No usable gamepad; str() is one line saying why and what to do."""


def evdev_available() -> bool:
    return importlib.util.find_spec("evdev") is not None


class Source(Protocol):
    path: str
    name: str

    def fileno(self) -> int: ...
    def read(self) -> list[tuple[int, int, int]]: ...
    def ranges(self) -> dict[int, AxisRange]: ...
    def state(self) -> tuple[dict[int, int], set[int]]: ...
    def keys(self) -> set[int]: ...
    def is_accelerometer(self) -> bool: ...
    def close(self) -> None: ...


class EvdevSource:
    """A real input device: /dev/input/eventN, or a stable /dev/input/by-id/...-event-joystick link."""

    def __init__(self, path: str) -> None:
        try:
            import evdev
        except ModuleNotFoundError:
            raise GamepadUnavailable(EVDEV_HINT) from None
        self._evdev = evdev
        self.path = path
        self.dev = evdev.InputDevice(path)  # non-blocking; FileNotFoundError / PermissionError pass up
        self.name = self.dev.name

    def fileno(self) -> int:
        return self.dev.fd

    def read(self) -> list[tuple[int, int, int]]:
        return [(e.type, e.code, e.value) for e in self.dev.read()]

    def ranges(self) -> dict[int, AxisRange]:
        caps = self.dev.capabilities(absinfo=True)
        return {code: AxisRange(info.min, info.max, info.flat) for code, info in caps.get(EV_ABS, [])}

    def state(self) -> tuple[dict[int, int], set[int]]:
        caps = self.dev.capabilities(absinfo=True)
        values = {code: info.value for code, info in caps.get(EV_ABS, [])}
        return values, set(self.dev.active_keys())

    def keys(self) -> set[int]:
        return set(self.dev.capabilities(absinfo=False).get(EV_KEY, []))

    def is_accelerometer(self) -> bool:
        return INPUT_PROP_ACCELEROMETER in self.dev.input_props()

    def close(self) -> None:
        try:
            self.dev.close()
        except OSError:
            pass


def event_paths(input_dir: str = INPUT_DIR) -> list[str]:
    """/dev/input/event* in numeric order (event2 before event10)."""
    def number(p: str) -> int:
        m = re.search(r"(\d+)$", p)
        return int(m.group(1)) if m else 0
    return sorted(glob.glob(os.path.join(input_dir, "event*")), key=number)


@dataclass(frozen=True)
class Candidate:
    path: str
    name: str
    suitable: bool
    why: str  # what it lacks, when not suitable


def check_device(src: Source, mapping: Mapping) -> Candidate:
    """Can this device fly the mapping? A gamepad: every mapped axis, game buttons, and not a
    pad's motion sensors (those have six axes too, and no buttons)."""
    axes = src.ranges()
    lacking = [a.source for a in mapping.axes.values() if a.code not in axes]
    if lacking:
        return Candidate(src.path, src.name, False, f"no {', '.join(lacking)}")
    if src.is_accelerometer():
        return Candidate(src.path, src.name, False, "a motion sensor, not sticks")
    if not any(k in GAME_BUTTONS for k in src.keys()):  # noqa: SIM118 (a Source method, not a dict)
        return Candidate(src.path, src.name, False, "no gamepad buttons")
    return Candidate(src.path, src.name, True, "")


Opener = Callable[[str], Source]
Lister = Callable[[], list[str]]


def _identity(path: str) -> tuple | None:
    """A device node's identity: a re-plugged device gets a new node (another inode)."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_ino, st.st_rdev, st.st_ctime_ns)


def open_gamepad(spec: str, mapping: Mapping, *, lister: Lister = event_paths, opener: Opener = EvdevSource,
                 not_pads: dict | None = None) -> Source:
    """`spec` "auto": the first device with the mapping's sticks (two, by default); else a device
    path. Raises GamepadUnavailable with the reason. not_pads: a cache the caller keeps between
    scans, so the keyboards and mice already looked at are not opened again and again."""
    if spec == "auto":
        denied = 0
        for path in lister():
            ident = _identity(path) if not_pads is not None else None
            if ident is not None and not_pads.get(path) == ident:
                continue
            try:
                src = opener(path)
            except PermissionError:
                denied += 1
                continue
            except OSError:
                continue  # gone between the listing and the open
            if check_device(src, mapping).suitable:
                return src
            src.close()
            if ident is not None:
                not_pads[path] = ident
        axes = ", ".join(a.source for a in mapping.axes.values())
        why = f"no gamepad found (a device with {axes} and gamepad buttons)"
        if denied:
            why += (f"; {denied} input device(s) could not be opened: permission denied "
                    "(join the 'input' group: sudo usermod -aG input $USER, then log in again)")
        raise GamepadUnavailable(why)
    try:
        src = opener(spec)
    except FileNotFoundError:
        raise GamepadUnavailable(
            f"{spec}: no such device (plugged in? `ls /dev/input/by-id/` lists the pads)"
        ) from None
    except PermissionError:
        raise GamepadUnavailable(
            f"{spec}: permission denied (join the 'input' group: sudo usermod -aG input $USER, then log in again)"
        ) from None
    except OSError as exc:
        raise GamepadUnavailable(f"{spec}: cannot open it: {exc.strerror or exc}") from None
    cand = check_device(src, mapping)
    if not cand.suitable:
        src.close()
        raise GamepadUnavailable(f"{spec} ({cand.name}) cannot fly this mapping: {cand.why}")
    return src


def describe(src: Source) -> str:
    """One line per axis for `python -m rov_hil.console.gamepad list`."""
    parts = [f"{abs_name(c)} {r.minimum}..{r.maximum}" for c, r in sorted(src.ranges().items())]
    return ", ".join(parts) or "no axes"
