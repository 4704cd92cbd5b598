"""The vehicle's clock as the recordings use it: seconds, monotonic across reboots and the
32-bit wrap of SERVO_OUTPUT_RAW.time_usec (every 71.6 minutes)."""

from __future__ import annotations

SERVO_WRAP_S = 2**32 / 1e6


class VehicleClock:
    """Seconds on the vehicle's clock, monotonic across reboots (which leave a 1 s gap)."""

    def __init__(self) -> None:
        self.offset_s = 0.0
        self.last_raw_s: float | None = None
        self.now_s: float | None = None  # latest time seen
        self.resets = 0

    def ms(self, time_boot_ms: int) -> float:
        return self._t(time_boot_ms / 1000.0)

    def usec32(self, time_usec: int) -> float:
        """SERVO_OUTPUT_RAW's 32-bit time_usec, unwrapped near the latest time seen."""
        raw = time_usec / 1e6
        if self.last_raw_s is not None:
            wraps = round((self.last_raw_s - raw) / SERVO_WRAP_S)
            raw += max(wraps, 0) * SERVO_WRAP_S
        return self._t(raw)

    def _t(self, raw_s: float) -> float:
        last = self.last_raw_s
        if last is None or raw_s >= last:
            self.last_raw_s = raw_s
        elif raw_s < last - 1.0:  # a reboot: continue 1 s after the latest time seen
            self.offset_s = (self.now_s or 0.0) + 1.0 - raw_s
            self.last_raw_s = raw_s
            self.resets += 1
        t = raw_s + self.offset_s
        if self.now_s is None or t > self.now_s:
            self.now_s = t
        return t
