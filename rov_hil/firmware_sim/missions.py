"""The vehicle's side of MAVLink's mission microservice, as both firmwares do it (ROV-LINK.md).

- Upload: a MISSION_COUNT starts a transfer with the station that sent it; the vehicle asks
  it for each item with MISSION_REQUEST_INT, asks again after REQUEST_TIMEOUT_S (at most
  REQUEST_TRIES times in all), and ends with a MISSION_ACK to it. Another station that starts
  an upload meanwhile is told DENIED. The new mission replaces the stored one only when every
  item has arrived and the mission is one the vehicle can fly (mission_from_items: local NED
  waypoints and speed items); otherwise the old one stays and a STATUSTEXT says why, just
  before the NACK. A count of 0 clears the mission.
- The items are kept as they arrived (every field), so a download returns exactly what was
  uploaded: MISSION_REQUEST_LIST -> MISSION_COUNT; MISSION_REQUEST_INT -> that item; all
  addressed to the station that asked.
- MISSION_CLEAR_ALL clears it (MISSION_ACK ACCEPTED).
- Fence and rally lists (mission_type 1, 2) are not kept: their lists are empty, an upload
  of one is UNSUPPORTED, clearing one is ACCEPTED. The deprecated float MISSION_REQUEST is
  answered UNSUPPORTED, so the station moves to MISSION_REQUEST_INT.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

from rov_hil.control.mission import Mission
from rov_hil.link.mission_protocol import mission_from_items
from rov_hil.telemetry import (
    MAV_MISSION_ACCEPTED,
    MAV_MISSION_DENIED,
    MAV_MISSION_INVALID,
    MAV_MISSION_INVALID_SEQUENCE,
    MAV_MISSION_NO_SPACE,
    MAV_MISSION_OPERATION_CANCELLED,
    MAV_MISSION_TYPE_ALL,
    MAV_MISSION_TYPE_MISSION,
    MAV_MISSION_UNSUPPORTED,
    MAV_SEVERITY_INFO,
    MAV_SEVERITY_WARNING,
    MissionAck,
    MissionClearAll,
    MissionCount,
    MissionItemInt,
    MissionRequestInt,
    MissionRequestList,
    OtherMessage,
    Record,
    StatusText,
)

MAX_MISSION_ITEMS = 200  # the emulated firmware's store (the board's holds 16)
REQUEST_TIMEOUT_S = 1.0  # an item not come by then is asked for again
REQUEST_TRIES = 5  # then the upload is abandoned (OPERATION_CANCELLED)

Station = tuple[int, int]  # (system, component) of a ground station


@dataclass
class _Upload:
    station: Station
    count: int
    items: list[MissionItemInt] = field(default_factory=list)
    asked_s: float = 0.0
    tries: int = 0


class MissionService:
    """One vehicle's mission store and transfers.

    capacity: the most items kept; on_mission(mission or None) hears every change of the
    mission the vehicle flies. speed() is the vehicle clock's rate against the wall clock:
    the patience is the ground station's, so at --speed N the emulated firmware waits N
    times REQUEST_TIMEOUT_S of its own clock.
    """

    def __init__(self, capacity: int, on_mission: Callable[[Mission | None], None],
                 speed: Callable[[], float] = lambda: 1.0) -> None:
        self.capacity = capacity
        self.on_mission = on_mission
        self.speed = speed
        self.items: list[MissionItemInt] = []  # as uploaded
        self._upload: _Upload | None = None

    def handle(self, rec: Record, station: Station, t_s: float) -> list[Record] | None:
        """Replies to a mission message from `station`, or None when rec is not one."""
        if isinstance(rec, MissionCount):
            return self._count(rec, station, t_s)
        if isinstance(rec, MissionItemInt):
            return self._item(rec, station, t_s)
        if isinstance(rec, MissionRequestList):
            n = len(self.items) if rec.mission_type == MAV_MISSION_TYPE_MISSION else 0
            return [MissionCount(n, *station, rec.mission_type)]
        if isinstance(rec, MissionRequestInt):
            if rec.mission_type == MAV_MISSION_TYPE_MISSION and 0 <= rec.seq < len(self.items):
                return [replace(self.items[rec.seq], target_system=station[0], target_component=station[1])]
            return [MissionAck(MAV_MISSION_INVALID_SEQUENCE, *station, rec.mission_type)]
        if isinstance(rec, MissionClearAll):
            if rec.mission_type in (MAV_MISSION_TYPE_MISSION, MAV_MISSION_TYPE_ALL) and self.items:
                self.items = []
                self.on_mission(None)
            return [MissionAck(MAV_MISSION_ACCEPTED, *station, rec.mission_type)]
        if isinstance(rec, OtherMessage) and rec.name == "MISSION_REQUEST":
            return [MissionAck(MAV_MISSION_UNSUPPORTED, *station, rec.fields.get("mission_type", 0))]
        return None

    def tick(self, t_s: float) -> list[Record]:
        """Ask again for an item that has not come, or give the upload up."""
        up = self._upload
        if up is None or t_s - up.asked_s < REQUEST_TIMEOUT_S * self.speed():
            return []
        if up.tries >= REQUEST_TRIES:
            self._upload = None
            return [StatusText(MAV_SEVERITY_WARNING, f"Mission upload abandoned: no item {len(up.items)}"),
                    MissionAck(MAV_MISSION_OPERATION_CANCELLED, *up.station)]
        return [self._ask(up, t_s)]

    # --- upload ---------------------------------------------------------------------------

    def _count(self, rec: MissionCount, station: Station, t_s: float) -> list[Record]:
        if rec.mission_type != MAV_MISSION_TYPE_MISSION:
            return [MissionAck(MAV_MISSION_UNSUPPORTED, *station, rec.mission_type)]
        up = self._upload
        if up is not None and up.station != station:
            return [StatusText(MAV_SEVERITY_WARNING, f"Mission refused: {up.station[0]}/{up.station[1]} is uploading"),
                    MissionAck(MAV_MISSION_DENIED, *station)]
        if rec.count > self.capacity:
            self._upload = None
            return [StatusText(MAV_SEVERITY_WARNING, f"Mission refused: {rec.count} items, room for {self.capacity}"),
                    MissionAck(MAV_MISSION_NO_SPACE, *station)]
        if rec.count == 0:
            self._upload = None
            if self.items:
                self.items = []
                self.on_mission(None)
            return [MissionAck(MAV_MISSION_ACCEPTED, *station)]
        self._upload = _Upload(station, rec.count)
        return [self._ask(self._upload, t_s)]

    def _item(self, item: MissionItemInt, station: Station, t_s: float) -> list[Record]:
        up = self._upload
        if up is None or up.station != station:
            return []  # no upload from this station: a late duplicate
        if item.seq != len(up.items):
            return [self._ask(up, t_s)]  # ask again for the one still missing
        up.items.append(item)
        if len(up.items) < up.count:
            up.tries = 0
            return [self._ask(up, t_s)]
        self._upload = None
        try:
            mission = mission_from_items(up.items)
        except ValueError as exc:
            # The reason first, so the ground station has it when the NACK arrives.
            return [StatusText(MAV_SEVERITY_WARNING, f"Mission refused: {exc}"),
                    MissionAck(MAV_MISSION_INVALID, *station)]
        self.items = list(up.items)
        self.on_mission(mission)
        words = f"Mission: {len(mission.waypoints)} waypoints, {mission.length_m:.0f} m"
        return [MissionAck(MAV_MISSION_ACCEPTED, *station), StatusText(MAV_SEVERITY_INFO, words)]

    @staticmethod
    def _ask(up: _Upload, t_s: float) -> MissionRequestInt:
        up.asked_s = t_s
        up.tries += 1
        return MissionRequestInt(len(up.items), *up.station)
