"""MAVLink's mission protocol for local-NED waypoint missions: items both ways, and the
ground-station side of the upload (on any rov_hil.link.vehicle_link.VehicleLink)."""

from __future__ import annotations

import math

from rov_hil.control.mission import Mission, Waypoint
from rov_hil.errors import UserError
from rov_hil.telemetry import (
    LOCAL_XY_SCALE,
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_LOCAL_NED,
    MAV_MISSION_ACCEPTED,
    MissionAck,
    MissionCount,
    MissionItemInt,
    MissionRequestInt,
    StatusText,
)


def mission_from_items(items: list[MissionItemInt]) -> Mission:
    """Waypoints from NAV_WAYPOINT items (local NED); DO_CHANGE_SPEED sets the next legs' speed."""
    speed = 0.5
    wps = []
    for it in items:
        if it.command == MAV_CMD_DO_CHANGE_SPEED:
            if not 0 < it.params[1] <= 2.0:
                raise ValueError(f"item {it.seq}: speed {it.params[1]:g} m/s out of range")
            speed = it.params[1]
        elif it.command == MAV_CMD_NAV_WAYPOINT:
            if it.frame != MAV_FRAME_LOCAL_NED:
                raise ValueError(f"item {it.seq}: only local NED waypoints (frame 1)")
            if not math.isfinite(it.z) or it.z < 0:
                raise ValueError(f"item {it.seq}: depth {it.z} not a depth")
            radius = it.params[1] if it.params[1] > 0 else 0.5
            wps.append(Waypoint(it.x / LOCAL_XY_SCALE, it.y / LOCAL_XY_SCALE, it.z, speed, radius))
        else:
            raise ValueError(f"item {it.seq}: command {it.command} not supported")
    if len(wps) < 2:
        raise ValueError("a mission needs at least two waypoints")
    return Mission("uploaded", tuple(wps))


def mission_to_items(mission: Mission) -> list[MissionItemInt]:
    """The upload form of a mission: a speed item wherever the speed changes, then the waypoint."""
    items: list[MissionItemInt] = []
    speed = None
    for wp in mission.waypoints:
        if wp.speed_m_s != speed:
            speed = wp.speed_m_s
            items.append(MissionItemInt(len(items), MAV_CMD_DO_CHANGE_SPEED, 0, 0, 0.0, (0.0, speed, -1.0, 0.0)))
        items.append(MissionItemInt(len(items), MAV_CMD_NAV_WAYPOINT, round(wp.north_m * LOCAL_XY_SCALE),
                                    round(wp.east_m * LOCAL_XY_SCALE), wp.depth_m,
                                    (0.0, wp.acceptance_radius_m, 0.0, 0.0)))
    return items



def upload_mission(link, mission: Mission, *, timeout_s: float = 3.0) -> int:
    """Upload a mission (COUNT, then each item as the vehicle requests it); return the item count.

    A one-line UserError when the vehicle refuses it or stops answering.
    """
    return upload_items(link, mission_to_items(mission), timeout_s=timeout_s)


def upload_items(link, items: list[MissionItemInt], *, timeout_s: float = 3.0) -> int:
    """Upload raw mission items by the protocol; see upload_mission."""
    reason = ""

    def wanted(f) -> bool:
        # One waiter sees every frame: the vehicle's reason (STATUSTEXT, sent just before a
        # NACK) is noted on the way, so a reason and its NACK in one read are both seen.
        nonlocal reason
        rec = f.record
        if isinstance(rec, StatusText) and rec.text.startswith("Mission"):
            reason = rec.text
        return isinstance(rec, (MissionRequestInt, MissionAck))

    reply = link.wait_for(wanted, timeout_s, before=lambda: link.send(MissionCount(len(items))))
    sent = 0
    while True:
        if reply is None:
            raise UserError(f"mission upload: the vehicle stopped answering after {sent} of {len(items)} items")
        rec = reply.record
        if isinstance(rec, MissionAck):
            if rec.result != MAV_MISSION_ACCEPTED:
                why = f": {reason}" if reason else ""
                raise UserError(f"mission upload refused by the vehicle (result {rec.result}){why}")
            return len(items)
        if not 0 <= rec.seq < len(items):
            raise UserError(f"mission upload: the vehicle asked for item {rec.seq} of {len(items)}")
        item = items[rec.seq]
        sent = max(sent, rec.seq + 1)
        reply = link.wait_for(wanted, timeout_s, before=lambda item=item: link.send(item))
