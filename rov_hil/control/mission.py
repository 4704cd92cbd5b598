"""Mission files: waypoints with depth and speed, in metres in a local NED frame (TOML)."""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rov_hil.core.numbers import finite_float, shown
from rov_hil.errors import UserError


class MissionFileError(UserError, ValueError):
    """A mission file that cannot be flown; the message is one line."""


# What a waypoint may be (a local NED frame around the launch point; the depth sensor's and
# the vehicle's speed range), and the most waypoints the vehicle stores.
WAYPOINT_BOUNDS = {"north_m": (-10_000.0, 10_000.0), "east_m": (-10_000.0, 10_000.0), "depth_m": (0.0, 100.0),
                   "speed_m_s": (0.05, 2.0), "acceptance_radius_m": (0.05, 10.0)}
MAX_WAYPOINTS = 200
# A lawnmower survey's parameters (hil mission lawnmower, a sweep spec's [mission]).
LAWNMOWER_BOUNDS = {"lanes": (1, 50), "lane_length_m": (0.5, 500.0), "lane_spacing_m": (0.1, 100.0),
                    "depth_m": WAYPOINT_BOUNDS["depth_m"], "speed_m_s": WAYPOINT_BOUNDS["speed_m_s"],
                    "heading_deg": (-360.0, 360.0), "acceptance_radius_m": WAYPOINT_BOUNDS["acceptance_radius_m"]}


@dataclass(frozen=True)
class Waypoint:
    north_m: float
    east_m: float
    depth_m: float
    speed_m_s: float = 0.5
    acceptance_radius_m: float = 0.5


@dataclass(frozen=True)
class Mission:
    name: str
    waypoints: tuple[Waypoint, ...]

    def legs(self):
        """Consecutive waypoint pairs (the straight lines to follow)."""
        return list(zip(self.waypoints[:-1], self.waypoints[1:]))

    @property
    def length_m(self) -> float:
        return sum(math.hypot(b.north_m - a.north_m, b.east_m - a.east_m) for a, b in self.legs())


def lawnmower(origin=(0.0, 0.0), lane_length_m=10.0, lane_spacing_m=2.0, lanes=4,
              depth_m=1.0, speed_m_s=0.5, heading_deg=0.0) -> Mission:
    """A lawnmower survey pattern: parallel lanes joined by short cross legs."""
    h = math.radians(heading_deg)
    ax, ay = math.cos(h), math.sin(h)  # along the lanes
    cx, cy = -ay, ax  # across
    pts = []
    for i in range(lanes):
        a0, a1 = (0.0, lane_length_m) if i % 2 == 0 else (lane_length_m, 0.0)
        c = i * lane_spacing_m
        for a in (a0, a1):
            pts.append(Waypoint(origin[0] + a * ax + c * cx, origin[1] + a * ay + c * cy, depth_m, speed_m_s))
    return Mission("lawnmower", tuple(pts))


def load_mission(path: str | Path) -> Mission:
    """Read and validate a mission file; errors are one line naming the file."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MissionFileError(f"{path}: no such mission file") from None
    except UnicodeDecodeError:
        raise MissionFileError(f"{path}: not a mission file (not UTF-8 text)") from None
    except OSError as exc:
        raise MissionFileError(f"{path}: cannot read the mission file ({exc.strerror})") from None
    except ValueError as exc:  # TOMLDecodeError, or an integer too long to read
        raise MissionFileError(f"{path}: not valid TOML ({exc})") from None
    meta = data.get("mission", {})
    if not isinstance(meta, dict):
        raise MissionFileError(f"{path}: [mission] must be a table")
    wps = data.get("waypoint")
    if not isinstance(wps, list) or len(wps) < 2:
        raise MissionFileError(f"{path}: a mission needs at least two [[waypoint]] tables")
    defaults = {key: _number(path, f"{key} in [mission]", meta.get(key, 0.5), key)
                for key in ("speed_m_s", "acceptance_radius_m")}
    out = []
    known = set(WAYPOINT_BOUNDS)
    for i, wp in enumerate(wps, 1):
        if not isinstance(wp, dict):
            raise MissionFileError(f"{path}: waypoint {i} must be a table")
        for key in wp:
            if key not in known:
                raise MissionFileError(f"{path}: unknown key '{key}' in waypoint {i}")
        values = {}
        for key in WAYPOINT_BOUNDS:
            if key not in wp:
                if key in defaults:
                    values[key] = defaults[key]
                    continue
                raise MissionFileError(f"{path}: missing key '{key}' in waypoint {i}")
            values[key] = _number(path, f"{key} in waypoint {i}", wp[key], key)
        out.append(Waypoint(**values))
    mission = Mission(str(meta.get("name", path.stem)), tuple(out))
    check_mission(mission, str(path))
    return mission


def _number(path, where: str, v, key: str) -> float:
    number = finite_float(v)
    if number is None:
        raise MissionFileError(f"{path}: {where} must be a finite number, got {shown(v)}")
    problem = _out_of_range(key, number)
    if problem:
        raise MissionFileError(f"{path}: {where} {problem}, got {shown(v)}")
    return number


def _out_of_range(key: str, v: float) -> str | None:
    lo, hi = WAYPOINT_BOUNDS[key]
    if lo == 0 and v < 0:
        return "must not be negative"
    return None if lo <= v <= hi else f"must be within [{lo:g}, {hi:g}]"


def check_mission(mission: Mission, source: str = "the mission") -> None:
    """MissionFileError (one line) unless every waypoint is within WAYPOINT_BOUNDS and there are
    between 2 and MAX_WAYPOINTS of them: what load_mission accepts, for a mission made here."""
    n = len(mission.waypoints)
    if not 2 <= n <= MAX_WAYPOINTS:
        raise MissionFileError(f"{source}: {n} waypoints; a mission has 2 to {MAX_WAYPOINTS} (what the vehicle stores)")
    for i, wp in enumerate(mission.waypoints, 1):
        for key in WAYPOINT_BOUNDS:
            v = getattr(wp, key)
            problem = "must be a finite number" if not math.isfinite(v) else _out_of_range(key, v)
            if problem:
                raise MissionFileError(f"{source}: {key} in waypoint {i} {problem}, got {v:g}")


def dump_mission(mission: Mission) -> str:
    """TOML text of a mission (the inverse of load_mission)."""
    lines = ["[mission]", f'name = "{mission.name}"', ""]
    for wp in mission.waypoints:
        lines += ["[[waypoint]]", f"north_m = {wp.north_m}", f"east_m = {wp.east_m}", f"depth_m = {wp.depth_m}",
                  f"speed_m_s = {wp.speed_m_s}", f"acceptance_radius_m = {wp.acceptance_radius_m}", ""]
    return "\n".join(lines)


def survey_errors(track: np.ndarray, mission: Mission) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cross-track and depth errors to the lane being flown, from the first waypoint reached;
    track rows are (t_s, north_m, east_m, depth_m, ...). Also [time the last lane ended]."""
    wps = mission.waypoints
    first = np.nonzero(
        np.hypot(track[:, 1] - wps[0].north_m, track[:, 2] - wps[0].east_m) < wps[0].acceptance_radius_m
    )[0]
    if len(first) == 0:
        return np.zeros(0), np.zeros(0), np.zeros(1)
    xte, depth_err = [], []
    i = int(first[0])
    leg = 0
    legs = mission.legs()
    end_t = track[-1, 0]
    while i < len(track) and leg < len(legs):
        a, b = legs[leg]
        alpha = math.atan2(b.east_m - a.east_m, b.north_m - a.north_m)
        length = math.hypot(b.east_m - a.east_m, b.north_m - a.north_m)
        rn, re = track[i, 1] - a.north_m, track[i, 2] - a.east_m
        along = rn * math.cos(alpha) + re * math.sin(alpha)
        if along >= length - b.acceptance_radius_m * 0.5:
            leg += 1
            end_t = track[i, 0]
            continue
        xte.append(-rn * math.sin(alpha) + re * math.cos(alpha))
        depth_err.append(track[i, 3] - b.depth_m)
        i += 1
    return np.array(xte), np.array(depth_err), np.array([end_t])
