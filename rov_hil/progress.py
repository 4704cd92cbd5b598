"""A plain progress bar on stderr for long headless work (only when stderr is a terminal)."""

from __future__ import annotations

import sys
import time


class Progress:
    """`with Progress("simulating", total) as bar: bar.update(done)`; silent when not a tty."""

    def __init__(self, label: str, total: float, *, stream=None, force: bool = False) -> None:
        self.label = label
        self.total = max(float(total), 1e-9)
        self.stream = stream or sys.stderr
        self.enabled = force or (hasattr(self.stream, "isatty") and self.stream.isatty())
        self._last_draw = 0.0
        self._start = time.monotonic()

    def update(self, done: float) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self._last_draw < 0.1 and done < self.total:
            return
        self._last_draw = now
        frac = min(max(done / self.total, 0.0), 1.0)
        width = 30
        bar = "#" * int(frac * width) + "-" * (width - int(frac * width))
        elapsed = now - self._start
        eta = elapsed / frac - elapsed if frac > 0 else 0.0
        self.stream.write(f"\r{self.label} [{bar}] {frac * 100:5.1f}%  eta {eta:4.0f} s")
        self.stream.flush()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        if self.enabled:
            self.update(self.total)
            self.stream.write("\n")
            self.stream.flush()
