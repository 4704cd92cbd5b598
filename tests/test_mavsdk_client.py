"""MAVSDK, a ground-station library nobody here wrote, against both firmwares.

Two ground stations at once: the project's link (system 255/190) holds the vehicle's serial
line and forwards it over UDP (--udp-out), where MAVSDK (245/190, its defaults) listens;
each must get its own answers. One vehicle per target serves the module; a last test puts
MAVSDK alone on the serial line.
"""

from __future__ import annotations

import json
import math
import socket
import threading
import time

import pytest

mavsdk = pytest.importorskip("mavsdk", reason="MAVSDK is in the test extra: pip install -e '.[test]'")

from mavsdk import Autopilot, ComponentType, Configuration, Mavsdk, Vehicle  # noqa: E402
from mavsdk.plugins.action import Action, ActionError  # noqa: E402
from mavsdk.plugins.manual_control import ManualControl  # noqa: E402
from mavsdk.plugins.mavlink_direct import MavlinkDirect, MavlinkMessage  # noqa: E402
from mavsdk.plugins.mission import Mission  # noqa: E402
from mavsdk.plugins.mission_raw import MissionItem, MissionRaw  # noqa: E402
from mavsdk.plugins.param import Param, ParamError  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, Telemetry  # noqa: E402

from rov_hil.telemetry import (  # noqa: E402
    MAV_CMD_DO_SET_MODE,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MODES,
    Altitude,
    CommandAck,
    CommandLong,
    Heartbeat,
    MissionAck,
    ServoOutputRaw,
    StatusText,
)

MAVSDK_SYSTEM = 245
MAV_CMD_REQUEST_MESSAGE = 512


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Station:
    """The project's ground station on the serial line, polled in its own thread (it also
    carries MAVSDK's UDP traffic both ways); the test reads what it heard."""

    def __init__(self, link) -> None:
        self.link = link
        self.frames: list = []
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            got = self.link.poll(0.01)
            if got:
                with self._cond:
                    self.frames.extend(got)
                    self._cond.notify_all()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)

    def mark(self) -> int:
        with self._cond:
            return len(self.frames)

    def since(self, mark: int, cls=None) -> list:
        with self._cond:
            frames = self.frames[mark:]
        return [f for f in frames if cls is None or isinstance(f.record, cls)]

    def wait(self, match, timeout_s: float, mark: int | None = None):
        """The first frame from the vehicle after mark that matches, or None."""
        start = self.mark() if mark is None else mark
        end = time.monotonic() + timeout_s
        with self._cond:
            while True:
                for f in self.frames[start:]:
                    if f.src_system == 1 and match(f):
                        return f
                start = len(self.frames)
                left = end - time.monotonic()
                if left <= 0:
                    return None
                self._cond.wait(left)

    def latest(self, cls):
        with self._cond:
            for f in reversed(self.frames):
                if f.src_system == 1 and isinstance(f.record, cls):
                    return f.record
        return None

    def mode(self) -> int | None:
        hb = self.latest(Heartbeat)
        return hb.custom_mode if hb else None

    def command(self, command: int, params: tuple = ()) -> CommandAck | None:
        mark = self.mark()
        self.link.send(CommandLong(command, tuple(params) + (0.0,) * (7 - len(params))))
        f = self.wait(lambda f: isinstance(f.record, CommandAck) and f.record.command == command
                      and f.record.target_system == 255, 3.0, mark)
        return f.record if f else None


def eventually(check, timeout_s: float = 5.0, period_s: float = 0.1):
    end = time.monotonic() + timeout_s
    while True:
        value = check()
        if value or time.monotonic() > end:
            return value
        time.sleep(period_s)


@pytest.fixture(scope="module")
def pair(module_target):
    """(target, our Station, MAVSDK's System) on one vehicle, for the module."""
    target = module_target
    port = free_udp_port()
    with target.link(speed=1.0, udp_out=("127.0.0.1", port)) as (vehicle, link):
        station = Station(link)
        sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
            system = sdk.first_autopilot(15.0)
            assert system is not None, "MAVSDK found no autopilot through the UDP forward"
            yield target, station, system
        finally:
            sdk.destroy()
            station.close()


def test_mavsdk_finds_a_submarine_that_follows_ardupilots_conventions(pair):
    target, station, system = pair
    assert system.get_system_id() == 1
    assert system.autopilot_type() == Autopilot.ARDUPILOT
    assert system.vehicle_type() == Vehicle.SUBMARINE


def test_mavsdk_reads_attitude_and_depth_as_the_vehicle_reports_them(pair):
    target, station, system = pair
    tel = Telemetry(system)
    alt = eventually(lambda: (a := tel.altitude()) and math.isfinite(a.altitude_local_m) and a)
    assert alt, "no ALTITUDE reached MAVSDK"
    ours = station.latest(Altitude)
    assert ours is not None
    assert alt.altitude_local_m == pytest.approx(ours.local_m, abs=0.05)
    assert -2.0 < alt.altitude_local_m < -0.5  # the vehicle starts about 1 m down
    assert alt.altitude_amsl_m == pytest.approx(alt.altitude_local_m, abs=1e-6)
    assert abs(alt.altitude_relative_m) < 0.2  # home is where it started
    att = eventually(lambda: (e := tel.attitude_euler()) and e.timestamp_us > 0 and e)
    assert att and abs(att.roll_deg) < 5 and abs(att.pitch_deg) < 5


def test_mavsdk_gets_sets_and_reads_back_parameters_and_is_refused_a_bad_one(pair):
    target, station, system = pair
    param = Param(system)
    assert param.get_param_float("FS_GCS_TIMEOUT") == pytest.approx(5.0)
    assert param.get_param_int("FS_PILOT_INPUT") == 1  # an INT8, C-cast as ArduPilot sends it
    param.set_param_int("FS_PILOT_INPUT", 0)
    assert param.get_param_int("FS_PILOT_INPUT") == 0
    param.set_param_int("FS_PILOT_INPUT", 1)
    param.set_param_float("HDG_KP", 5.5)
    assert param.get_param_float("HDG_KP") == pytest.approx(5.5)
    param.set_param_float("HDG_KP", 4.0)
    mark = station.mark()
    with pytest.raises(ParamError):
        param.set_param_float("RELAY_DWELL_S", 7.0)  # out of range: the old value echoed, never 7
    assert param.get_param_float("RELAY_DWELL_S") == pytest.approx(0.05)
    texts = [f.record.text for f in station.since(mark, StatusText)]
    assert "RELAY_DWELL_S=7 refused: range 0..5" in texts
    with pytest.raises(ParamError):
        param.get_param_int("HDG_KP")  # a REAL32 is not read as an integer


def test_mavsdk_arms_and_disarms_and_both_stations_see_it(pair):
    target, station, system = pair
    action, tel = Action(system), Telemetry(system)
    action.arm()
    assert eventually(lambda: tel.armed())
    assert eventually(lambda: (hb := station.latest(Heartbeat)) and hb.armed)
    action.disarm()
    assert eventually(lambda: not tel.armed())
    assert eventually(lambda: not station.latest(Heartbeat).armed)


def test_mavsdk_drives_the_relays_by_manual_control(pair):
    target, station, system = pair
    action, manual = Action(system), ManualControl(system)
    for _ in range(5):
        manual.set_manual_control_input(0.0, 0.0, 0.5, 0.0)  # neutral first: the pilot failsafe hears it
    action.arm()
    try:
        mark = station.mark()
        end = time.monotonic() + 3.0
        while time.monotonic() < end:
            manual.set_manual_control_input(1.0, 0.0, 0.5, 0.0)  # full ahead, vertical neutral
            time.sleep(0.05)
        servos = [f.record.servo_us[:3] for f in station.since(mark, ServoOutputRaw) if f.src_system == 1]
        assert (1900, 1900, 1500) in servos
    finally:
        action.disarm()
    assert eventually(lambda: (s := station.latest(ServoOutputRaw)) and s.servo_us[:3] == (1500, 1500, 1500))


def test_a_mission_uploaded_by_mavsdk_comes_back_identical_and_is_cleared(pair):
    target, station, system = pair
    raw, mission = MissionRaw(system), Mission(system)
    # Values a float32 holds exactly, so the items compare as the wire carries them; every
    # field varies: the current flag, autocontinue, the speed item first.
    items = [MissionItem(0, 1, 178, 0, 1, 0.0, 0.375, -1.0, 0.0, 0, 0, 0.0, 0),
             MissionItem(1, 1, 16, 1, 1, 0.0, 0.5, 0.0, 0.0, 0, 0, 1.0, 0),
             MissionItem(2, 1, 16, 0, 1, 0.0, 0.5, 0.0, 0.0, 40000, 0, 1.25, 0),
             MissionItem(3, 1, 16, 0, 0, 0.0, 0.75, 0.0, 0.0, 40000, 20000, 1.5, 0)]
    mark = station.mark()
    raw.upload_mission(items)
    down = raw.download_mission()
    assert [str(i) for i in down] == [str(i) for i in items]
    # The mission's replies went to MAVSDK, not to the other station.
    acks = [f.record for f in station.since(mark, MissionAck) if f.src_system == 1]
    assert acks and all(a.target_system == MAVSDK_SYSTEM for a in acks)
    mission.clear_mission()  # MISSION_CLEAR_ALL
    assert raw.download_mission() == []


def test_mavsdk_sets_a_message_rate_that_the_vehicle_keeps(pair):
    target, station, system = pair
    tel = Telemetry(system)
    tel.set_rate_altitude(2.0)
    try:
        time.sleep(0.5)
        mark = station.mark()
        time.sleep(3.0)
        n = len([f for f in station.since(mark, Altitude) if f.src_system == 1])
        assert 4 <= n <= 8, f"{n} ALTITUDE in 3 s at 2 Hz"
    finally:
        tel.set_rate_altitude(10.0)


def test_mavsdk_shows_the_vehicles_modes_and_cannot_set_one_that_is_not_ardusubs(pair):
    target, station, system = pair
    tel, action, direct = Telemetry(system), Action(system), MavlinkDirect(system)
    assert station.command(MAV_CMD_DO_SET_MODE, (1.0, float(MODES["STABILIZE"]))).result == MAV_RESULT_ACCEPTED
    assert eventually(lambda: tel.flight_mode() == FlightMode.STABILIZED)
    assert station.command(MAV_CMD_DO_SET_MODE, (1.0, float(MODES["ALT_HOLD"]))).result == MAV_RESULT_ACCEPTED
    assert eventually(lambda: tel.flight_mode() == FlightMode.ALTCTL)
    # MAVSDK knows no ArduPilot submarine modes: "hold" and "return" are refused before they
    # reach the vehicle, and nothing changes.
    for call in (action.hold, action.return_to_launch):
        with pytest.raises(ActionError):
            call()
    # The PX4 encoding of "hold" (main mode 4, sub mode 3), as MAVSDK sends it to a PX4:
    # refused, to MAVSDK, and the mode stays.
    mark = station.mark()
    fields = {"target_system": 1, "target_component": 1, "command": MAV_CMD_DO_SET_MODE, "confirmation": 0,
              "param1": 1.0, "param2": 4.0, "param3": 3.0, "param4": 0.0, "param5": 0.0, "param6": 0.0, "param7": 0.0}
    direct.send_message(MavlinkMessage("COMMAND_LONG", MAVSDK_SYSTEM, 190, 1, 1, json.dumps(fields)))
    ack = station.wait(lambda f: isinstance(f.record, CommandAck) and f.record.command == MAV_CMD_DO_SET_MODE,
                       3.0, mark)
    assert ack is not None and ack.record.result == MAV_RESULT_DENIED
    assert ack.record.target_system == MAVSDK_SYSTEM
    time.sleep(1.5)
    assert station.mode() == MODES["ALT_HOLD"] and tel.flight_mode() == FlightMode.ALTCTL
    assert station.command(MAV_CMD_DO_SET_MODE, (1.0, float(MODES["MANUAL"]))).result == MAV_RESULT_ACCEPTED


def test_each_of_two_ground_stations_gets_its_own_command_acks(pair):
    target, station, system = pair
    direct = MavlinkDirect(system)
    mark = station.mark()
    assert station.command(MAV_CMD_REQUEST_MESSAGE, (148.0,)).result == MAV_RESULT_ACCEPTED
    fields = {"target_system": 1, "target_component": 1, "command": 31000, "confirmation": 0, "param1": 0.0,
              "param2": 0.0, "param3": 0.0, "param4": 0.0, "param5": 0.0, "param6": 0.0, "param7": 0.0}
    direct.send_message(MavlinkMessage("COMMAND_LONG", MAVSDK_SYSTEM, 190, 1, 1, json.dumps(fields)))
    theirs = station.wait(lambda f: isinstance(f.record, CommandAck) and f.record.command == 31000, 3.0, mark)
    assert theirs is not None and (theirs.record.target_system, theirs.record.target_component) == (MAVSDK_SYSTEM, 190)
    ours = [f.record for f in station.since(mark, CommandAck) if f.record.command == MAV_CMD_REQUEST_MESSAGE]
    assert ours and all(a.target_system == 255 for a in ours)


def test_mavsdk_alone_on_the_serial_line_finds_arms_and_reads_depth(target):
    with target.vehicle(speed=1.0) as vehicle:
        sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            sdk.add_any_connection(f"serial://{vehicle.path}:115200")
            system = sdk.first_autopilot(15.0)
            assert system is not None and system.vehicle_type() == Vehicle.SUBMARINE
            tel, action = Telemetry(system), Action(system)
            assert eventually(lambda: math.isfinite(tel.altitude().altitude_local_m))
            action.arm()  # MAVSDK's own heartbeats keep the GCS failsafe quiet
            assert eventually(lambda: tel.armed())
            action.disarm()
        finally:
            sdk.destroy()
