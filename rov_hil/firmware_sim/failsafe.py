"""The two failsafes of ROV-LINK.md, timed on the vehicle clock.

- GCS: no ground-station HEARTBEAT for FS_GCS_TIMEOUT seconds -> failsafe active; if armed,
  disarm. Active (system_status CRITICAL) until a GCS heartbeat is heard again.
- Pilot input: in MANUAL and armed, no MANUAL_CONTROL for FS_PILOT_TIMEOUT seconds ->
  controls to neutral, then disarm (ArduSub's FS_PILOT_INPUT = disarm, both in the same
  control step). Active until pilot input comes back.

Both are announced once per occurrence in a STATUSTEXT; the board acts on the returned events.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class FailsafeEvent:
    kind: str  # "gcs" | "pilot" | "gcs_clear" | "pilot_clear"
    text: str
    disarm: bool = False
    neutral: bool = False


class Failsafes:
    def __init__(self) -> None:
        self.last_gcs_s: float | None = None  # None: no ground station ever heard
        self.last_pilot_s: float | None = None
        self.gcs_active = False
        self.pilot_active = False

    @property
    def active(self) -> bool:
        return self.gcs_active or self.pilot_active

    def gcs_heartbeat(self, t_s: float) -> list[FailsafeEvent]:
        self.last_gcs_s = t_s
        if self.gcs_active:
            self.gcs_active = False
            return [FailsafeEvent("gcs_clear", "GCS heartbeat back: GCS failsafe cleared")]  # <= 50 chars
        return []

    def pilot_input(self, t_s: float) -> list[FailsafeEvent]:
        self.last_pilot_s = t_s
        if self.pilot_active:
            self.pilot_active = False
            return [FailsafeEvent("pilot_clear", "Pilot input back: pilot failsafe cleared")]
        return []

    def armed(self, t_s: float) -> None:
        """Arming restarts the timers: the pilot gets a full timeout to start sending input."""
        self.last_pilot_s = t_s
        if self.last_gcs_s is None:
            self.last_gcs_s = t_s

    def check(self, t_s: float, *, armed: bool, manual: bool, gcs_enabled: bool, gcs_timeout_s: float,
              pilot_enabled: bool, pilot_timeout_s: float) -> list[FailsafeEvent]:
        events: list[FailsafeEvent] = []
        if (gcs_enabled and not self.gcs_active and self.last_gcs_s is not None
                and t_s - self.last_gcs_s >= gcs_timeout_s):
            self.gcs_active = True
            age = t_s - self.last_gcs_s
            what = "disarmed" if armed else "was disarmed"
            events.append(FailsafeEvent("gcs", f"GCS failsafe: no heartbeat for {age:.1f} s: {what}", disarm=armed))
        if (pilot_enabled and armed and manual and not self.pilot_active and self.last_pilot_s is not None
                and t_s - self.last_pilot_s >= pilot_timeout_s):
            self.pilot_active = True
            age = t_s - self.last_pilot_s
            events.append(FailsafeEvent(
                "pilot", f"Pilot failsafe: no input {age:.1f} s: neutral, disarmed",
                disarm=True, neutral=True))
        return events
