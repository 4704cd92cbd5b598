"""The contract between the link layer and its consumers (console, recorder, scripts).

Consumers see typed records (rov_hil.telemetry) through this small surface and never a
pymavlink object, so the console can be fed by a serial link, a pty to the emulated
firmware, or a .tlog replay alike.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

from rov_hil.telemetry import Frame, Record


@dataclass(frozen=True)
class LinkHealth:
    """Link quality as a pilot reads it; ages in seconds, rates in messages per second."""

    connected: bool
    heartbeat_age_s: float | None  # None: never heard a vehicle heartbeat
    rates_hz: dict[str, float] = field(default_factory=dict)
    received: int = 0
    lost: int = 0  # from sequence-number gaps
    loss_pct: float = 0.0
    bad_bytes: int = 0
    crc_errors: int = 0
    signature_rejects: int = 0
    command_rtt_s: float | None = None  # last COMMAND_LONG -> COMMAND_ACK round trip
    tx_bytes: int = 0
    rx_bytes: int = 0
    signed: bool = False  # MAVLink 2 signing on: this side signs and checks signatures
    ended: bool = False  # a recording played to its end: no more data will come, nothing is lost

    @property
    def link_lost(self) -> bool:
        """True when a pilot must be warned: disconnected or no heartbeat for 3 s (as QGC).
        A replay that has ended is not a lost link."""
        if self.ended:
            return False
        return (not self.connected) or self.heartbeat_age_s is None or self.heartbeat_age_s > 3.0


class Link(Protocol):
    """What a consumer may do with a link. Implementations: rov_hil.link.vehicle_link.VehicleLink."""

    def poll(self, timeout_s: float = 0.05) -> list[Frame]:
        """Read whatever has arrived (waiting at most timeout_s); every frame is also logged."""

    def send(self, record: Record) -> None:
        """Encode, write and log one record to the vehicle."""

    def health(self) -> LinkHealth:
        """Current link health."""

    def close(self) -> None:
        """Close the transport and the log."""
