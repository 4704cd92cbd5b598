"""Recorded gamepad streams, played through a pipe into the same service a device feeds.

A recording is JSON lines: a header with the device (name, every axis's min/max/flat/value at
the start, its buttons), then one event a line, `[t_s, type, code, value]`, and the device's
coming and going as `[t_s, "unplug"]` / `[t_s, "replug"]`. `python -m rov_hil.console.gamepad
record` writes one from a real pad; the tests write theirs with the kernel's codes.

PipeSource carries the events as the kernel's own `struct input_event` (timeval, u16 type,
u16 code, s32 value) through a real pipe: select() wakes on it as on a device, and the end of
the pipe reads as the device vanishing (ENODEV), as an unplugged pad does.
"""

from __future__ import annotations

import errno
import json
import os
import struct
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from rov_hil.console.gamepad.codes import EV_ABS, EV_KEY, EV_SYN, SYN_REPORT, abs_name, key_name
from rov_hil.console.gamepad.reader import AxisRange

INPUT_EVENT = struct.Struct("llHHi")  # struct input_event on a 64-bit Linux


@dataclass
class Recording:
    name: str
    axes: dict[int, tuple[int, int, int, int]]  # code -> (min, max, flat, value at start)
    keys: tuple[int, ...]
    events: list[tuple] = field(default_factory=list)  # (t_s, type, code, value) | (t_s, "unplug"|"replug")

    def save(self, path: str | Path) -> None:
        with open(path, "w", encoding="utf-8") as f:
            head = {"name": self.name, "axes": {abs_name(c): list(v) for c, v in self.axes.items()},
                    "axis_codes": {abs_name(c): c for c in self.axes}, "keys": list(self.keys),
                    "key_names": [key_name(k) for k in self.keys]}
            f.write(json.dumps(head) + "\n")
            for ev in self.events:
                f.write(json.dumps(list(ev)) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> Recording:
        lines = Path(path).read_text(encoding="utf-8").splitlines()
        if not lines:
            raise ValueError(f"{path}: empty recording")
        head = json.loads(lines[0])
        codes = head["axis_codes"]
        axes = {int(codes[n]): tuple(v) for n, v in head["axes"].items()}
        return cls(head["name"], axes, tuple(head["keys"]), [tuple(json.loads(x)) for x in lines[1:] if x.strip()])


class PipeSource:
    """A gamepad whose events arrive through a pipe (see the module doc)."""

    def __init__(self, name: str, axes: dict[int, tuple[int, int, int, int]], keys=(), path: str = "replay") -> None:
        self.name = name
        self.path = path
        self._axes = dict(axes)
        self._keys = tuple(keys)
        self._values = {c: v[3] for c, v in axes.items()}
        self._held: set[int] = set()
        self._r, self._w = os.pipe()
        os.set_blocking(self._r, False)
        self._lock = threading.Lock()
        self._buf = b""
        self.closed = False
        self.opened = threading.Event()  # a reader has opened it: events written from now on reach it

    @classmethod
    def from_recording(cls, rec: Recording, path: str = "replay") -> PipeSource:
        return cls(rec.name, rec.axes, rec.keys, path)

    # -- the device's side ------------------------------------------------------------------

    def write(self, events) -> None:
        """Events as the kernel would queue them (type, code, value); a frame ends with
        (EV_SYN, SYN_REPORT, 0)."""
        now = time.time()
        sec, usec = int(now), int((now % 1) * 1e6)
        data = b""
        with self._lock:
            for t, c, v in events:
                data += INPUT_EVENT.pack(sec, usec, t, c, v)
                if t == EV_ABS:
                    self._values[c] = v
                elif t == EV_KEY:
                    (self._held.add if v else self._held.discard)(c)
            if self._w >= 0:
                os.write(self._w, data)

    def frame(self, *changes) -> None:
        """One frame: the changes, then SYN_REPORT."""
        self.write(list(changes) + [(EV_SYN, SYN_REPORT, 0)])

    def unplug(self) -> None:
        with self._lock:
            if self._w >= 0:
                os.close(self._w)
                self._w = -1

    # -- the reader's side (Source) ---------------------------------------------------------

    def fileno(self) -> int:
        return self._r

    def read(self) -> list[tuple[int, int, int]]:
        if self.closed:
            raise OSError(errno.EBADF, "closed")
        data = os.read(self._r, INPUT_EVENT.size * 64)  # BlockingIOError when empty, as a device
        if not data:
            raise OSError(errno.ENODEV, "No such device")
        data = self._buf + data
        n = len(data) // INPUT_EVENT.size
        self._buf = data[n * INPUT_EVENT.size:]
        return [INPUT_EVENT.unpack_from(data, i * INPUT_EVENT.size)[2:] for i in range(n)]

    def ranges(self) -> dict[int, AxisRange]:
        return {c: AxisRange(v[0], v[1], v[2]) for c, v in self._axes.items()}

    def state(self) -> tuple[dict[int, int], set[int]]:
        with self._lock:
            return dict(self._values), set(self._held)

    def keys(self) -> set[int]:
        return set(self._keys)

    def is_accelerometer(self) -> bool:
        return False

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            os.close(self._r)
            self.unplug()


class DeviceDirectory:
    """Which recorded devices are 'plugged in' now: the lister and opener the service takes
    in place of /dev/input and evdev.InputDevice."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._devices: dict[str, PipeSource] = {}
        self.opens = 0

    def plug(self, source: PipeSource) -> PipeSource:
        with self._lock:
            self._devices[source.path] = source
        return source

    def unplug(self, path: str) -> None:
        with self._lock:
            src = self._devices.pop(path, None)
        if src is not None:
            src.unplug()

    def lister(self) -> list[str]:
        with self._lock:
            return sorted(self._devices)

    def opener(self, path: str) -> PipeSource:
        with self._lock:
            src = self._devices.get(path)
        if src is None:
            raise FileNotFoundError(errno.ENOENT, "No such file or directory", path)
        self.opens += 1
        src.opened.set()
        return src


def play(rec: Recording, directory: DeviceDirectory, path: str = "/dev/input/event-replay", *,
         speed: float = 1.0, stop: threading.Event | None = None) -> threading.Thread:
    """Play a recording in real time (x speed) into `directory` on a thread: the device is
    plugged at the start, and unplugged and re-plugged where the recording says. The clock
    starts when a reader has opened the device (a device queues nothing for a reader that has
    not opened it yet); a re-plug waits for the reopen likewise, its time shifting what follows."""
    src = directory.plug(PipeSource.from_recording(rec, path))

    def wait_open(s: PipeSource) -> float:
        while not s.opened.wait(0.01):
            if stop is not None and stop.is_set():
                break
        return time.monotonic()

    def run() -> None:
        nonlocal src
        t0 = wait_open(src)
        frame: list[tuple[int, int, int]] = []
        for ev in rec.events:
            due = t0 + ev[0] / speed
            while (stop is None or not stop.is_set()) and time.monotonic() < due:
                time.sleep(min(0.005, max(0.0, due - time.monotonic())))
            if stop is not None and stop.is_set():
                return
            if ev[1] == "unplug":
                directory.unplug(path)
            elif ev[1] == "replug":
                src = directory.plug(PipeSource.from_recording(rec, path))
                before = time.monotonic()
                t0 += wait_open(src) - before
            else:
                frame.append(tuple(ev[1:4]))
                if ev[1] == EV_SYN:
                    src.write(frame)
                    frame = []

    th = threading.Thread(target=run, name="gamepad-replay", daemon=True)
    th.start()
    return th
