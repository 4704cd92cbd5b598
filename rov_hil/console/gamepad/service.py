"""The gamepad service: a thread that finds the pad, reads it, notices it vanish and finds it
again, and hands the console the stick demand, the button actions and what happened.

- `--gamepad auto`: the first device with the mapping's sticks; PATH: that device (a
  /dev/input/by-id/...-event-joystick link survives re-plugging); "none": no service.
- Unplugged (or a wireless pad's battery gone: the kernel removes its device): the read
  fails, the demand is neutral from that instant, `on_lost` fires (the console sends a
  neutral MANUAL_CONTROL at once), the status says "lost" (the banner), and the service looks
  for the pad again every `rescan_s`.
- Re-plugged: the reader starts afresh; sticks that do not read centred are ignored and
  reported until they centre (see reader.GamepadReader), and the console refuses to arm.
"""

from __future__ import annotations

import select
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from rov_hil.console.gamepad.device import GamepadUnavailable, Lister, Opener, Source, event_paths, open_gamepad
from rov_hil.console.gamepad.mapping import Mapping
from rov_hil.console.gamepad.reader import NEUTRAL_STICKS, GamepadReader, StickDemand
from rov_hil.telemetry import MAV_SEVERITY_CRITICAL, MAV_SEVERITY_INFO, MAV_SEVERITY_NOTICE, MAV_SEVERITY_WARNING

RESCAN_S = 0.5
SELECT_S = 0.05


@dataclass(frozen=True)
class GamepadStatus:
    state: str  # "searching" (not found yet) | "connected" | "lost" (was connected, gone)
    name: str | None = None
    path: str | None = None
    detail: str = ""  # why not found, why lost
    off_centre: str | None = None  # a stick reading off centre while the pad is untrusted
    centre_required: bool = False  # sticks ignored until they centre (drift at start, all-stop)
    lost_at_s: float | None = None
    sticks: StickDemand = NEUTRAL_STICKS
    raw: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)  # forward, lateral, vertical, yaw: normalised
    connections: int = 0

    @property
    def drift(self) -> bool:
        """A stick that does not centre: report it, do not arm."""
        return self.state == "connected" and self.centre_required and self.off_centre is not None


class Gamepad:
    def __init__(self, spec: str, mapping: Mapping, *, lister: Lister = event_paths, opener: Opener | None = None,
                 rescan_s: float = RESCAN_S, clock=time.monotonic,
                 on_lost: Callable[[], None] | None = None) -> None:
        if opener is None:
            from rov_hil.console.gamepad.device import EvdevSource
            opener = EvdevSource
        self.spec = spec
        self.mapping = mapping
        self._lister = lister
        self._opener = opener
        self.rescan_s = rescan_s
        self._clock = clock
        self.on_lost = on_lost
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._src: Source | None = None
        self._reader: GamepadReader | None = None
        self._status = GamepadStatus("searching", detail="looking for a gamepad")
        self._actions: list[str] = []
        self._events: list[tuple[int, str]] = []
        self._connections = 0
        self._last_reason = ""
        self._not_pads: dict = {}  # input devices seen not to be gamepads (auto)
        self.lost_count = 0

    # -- lifecycle --------------------------------------------------------------------------

    def start(self) -> Gamepad:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="gamepad", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        with self._lock:
            if self._src is not None:
                self._src.close()
                self._src = None

    def __enter__(self) -> Gamepad:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # -- what the console reads (any thread) ------------------------------------------------

    def demand(self) -> StickDemand:
        """The sticks now; neutral when there is no trusted pad."""
        with self._lock:
            return self._status.sticks if self._status.state == "connected" else NEUTRAL_STICKS

    def status(self) -> GamepadStatus:
        with self._lock:
            return self._status

    def take_actions(self) -> list[str]:
        with self._lock:
            out, self._actions = self._actions, []
            return out

    def take_events(self) -> list[tuple[int, str]]:
        """(MAV_SEVERITY_*, text) for the console's message log."""
        with self._lock:
            out, self._events = self._events, []
            return out

    def require_centre(self) -> None:
        """all-stop: ignore the sticks until they are let go."""
        with self._lock:
            if self._reader is not None:
                self._reader.require_centre()
                self._publish()

    # -- the thread -------------------------------------------------------------------------

    def _run(self) -> None:
        next_scan = 0.0
        while not self._stop.is_set():
            src = self._src
            if src is None:
                now = self._clock()
                if now >= next_scan:
                    self._try_open()
                    next_scan = now + self.rescan_s
                if self._src is None:
                    self._stop.wait(min(SELECT_S, self.rescan_s))
                continue
            try:
                ready, _, _ = select.select([src], [], [], SELECT_S)
                if not ready:
                    continue
                events = src.read()
            except BlockingIOError:
                continue
            except (OSError, ValueError) as exc:  # ENODEV: unplugged
                self._lost(exc)
                continue
            with self._lock:
                reader = self._reader
                actions = reader.feed(events)
                if reader.needs_resync:
                    try:
                        values, keys = src.state()
                        reader.resync(values, keys)
                    except OSError:
                        pass  # the next read says it is gone
                was_required = self._status.centre_required
                self._actions += actions
                self._publish()
                if was_required and not self._status.centre_required:
                    self._events.append((MAV_SEVERITY_INFO, "gamepad: sticks centred, in control"))

    def _try_open(self) -> None:
        try:
            src = open_gamepad(self.spec, self.mapping, lister=self._lister, opener=self._opener,
                               not_pads=self._not_pads)
        except GamepadUnavailable as exc:
            self._not_found(str(exc))
            return
        try:
            values, keys = src.state()
            reader = GamepadReader(self.mapping, src.ranges(), values, keys)
        except (OSError, ValueError) as exc:  # gone again while being opened
            src.close()
            self._not_found(f"{src.path}: {exc}")
            return
        with self._lock:
            self._src, self._reader = src, reader
            self._connections += 1
            again = self._status.state == "lost"
            self._publish(detail="")
            word = "back" if again else "connected"
            self._events.append((MAV_SEVERITY_NOTICE, f"gamepad {word}: {src.name} ({src.path})"))
            if reader.off_centre is not None:
                self._events.append(
                    (
                        MAV_SEVERITY_WARNING,
                        f"gamepad: a stick is not centred: {reader.off_centre}; "
                        "sticks ignored and arming refused until it centres",
                    )
                )
        self._last_reason = ""

    def _not_found(self, reason: str) -> None:
        with self._lock:
            if self._status.state == "lost":
                self._status = GamepadStatus(
                    "lost",
                    self._status.name,
                    self._status.path,
                    self._status.detail,
                    lost_at_s=self._status.lost_at_s,
                    connections=self._connections,
                )
            else:
                self._status = GamepadStatus("searching", detail=reason, connections=self._connections)
            if reason != self._last_reason:  # once per new reason, while searching or lost
                self._events.append((MAV_SEVERITY_INFO, f"gamepad: {reason}"))
        self._last_reason = reason

    def _lost(self, exc: Exception) -> None:
        with self._lock:
            src, self._src, self._reader = self._src, None, None
            name, path = (src.name, src.path) if src is not None else (None, None)
            why = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
            self._status = GamepadStatus(
                "lost",
                name,
                path,
                f"{why}: unplugged or its battery is flat",
                lost_at_s=self._clock(),
                connections=self._connections,
            )
            self._events.append((MAV_SEVERITY_CRITICAL, f"GAMEPAD LOST: {name}: neutral sent"))
            self.lost_count += 1
        if src is not None:
            src.close()
        if self.on_lost is not None:
            self.on_lost()

    def _publish(self, detail: str | None = None) -> None:
        """Copy the reader's state into the status (under the lock)."""
        r, src = self._reader, self._src
        if r is None or src is None:
            return
        self._status = GamepadStatus(
            "connected",
            src.name,
            src.path,
            self._status.detail if detail is None else detail,
            off_centre=r.off_centre,
            centre_required=r.centre_required,
            sticks=r.sticks(),
            raw=tuple(r.normalised(n) for n in ("forward", "lateral", "vertical", "yaw")),  # type: ignore[arg-type]
            connections=self._connections,
        )
