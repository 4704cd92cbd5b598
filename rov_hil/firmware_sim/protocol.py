"""What the emulated board does with each message (ROV-LINK.md), as the board firmware does:
commands and modes, the parameter protocol, and the routing of the mission, connection and
HIL messages. Every reply goes to whoever asked: a COMMAND_ACK carries the sender's system
and component, the mission microservice answers the station that spoke.

A mode request is accepted only when it names one of this vehicle's modes unambiguously:
DO_SET_MODE with the custom-mode flag in param1, an ArduSub mode number in param2 and no
sub mode in param3 (PX4's encoding, main mode in param2 and sub mode in param3, would make
MAVSDK's "hold" read as GUIDED); SET_MODE with the custom-mode flag in base_mode.

BoardProtocol is the Board's (rov_hil.firmware_sim.board) message side; it needs the Board's
state (armed, custom_mode, params, urgent, ...) and its arm(), disarm() and _events().
"""

from __future__ import annotations

import math
from collections import deque

from rov_hil.firmware_sim.gcs import ftp_refusal
from rov_hil.firmware_sim.pilot import clamp
from rov_hil.telemetry import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_UNSUPPORTED,
    MAV_SEVERITY_INFO,
    MAV_SEVERITY_NOTICE,
    MAV_SEVERITY_WARNING,
    MAV_TYPE_GCS,
    MODE_NAMES,
    MODES,
    VEHICLE_COMPONENT,
    VEHICLE_SYSTEM,
    CommandAck,
    CommandLong,
    FileTransfer,
    Frame,
    Heartbeat,
    HilSensor,
    ManualControl,
    OtherMessage,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    ParamValue,
    SetPositionTargetLocalNed,
)

MAV_CMD_DO_SET_RELAY = 181
# The modes that need a position source (refused without one: "Mode AUTO refused: ...").
POSITION_MODES = frozenset(MODES[m] for m in ("AUTO", "GUIDED", "POSHOLD"))


def for_us(system: int, component: int) -> bool:
    return system in (0, VEHICLE_SYSTEM) and component in (0, VEHICLE_COMPONENT)


def command_from_int(fields: dict) -> CommandLong:
    """COMMAND_INT as the COMMAND_LONG it stands for: x, y, z in params 5-7 (the commands
    this vehicle takes read params 1-4 only)."""
    params = (fields.get("param1", 0.0), fields.get("param2", 0.0), fields.get("param3", 0.0),
              fields.get("param4", 0.0), float(fields.get("x", 0)), float(fields.get("y", 0)),
              fields.get("z", 0.0))
    return CommandLong(fields.get("command", 0), params, fields.get("target_system", 0),
                       fields.get("target_component", 0))


def _float_words(v: float) -> str:
    return str(v)  # Python's float text, which the board prints too ("7.0", "nan")


class BoardProtocol:
    # --- routing --------------------------------------------------------------------------

    def handle(self, frame: Frame, t_s: float) -> None:
        rec = frame.record
        station = (frame.src_system, frame.src_component)
        if station == (VEHICLE_SYSTEM, VEHICLE_COMPONENT):
            return  # our own echo
        if isinstance(rec, (Heartbeat, ManualControl, HilSensor)):
            self._stream(rec, t_s)
            return
        target = (getattr(rec, "target_system", 0), getattr(rec, "target_component", 0))
        if isinstance(rec, OtherMessage):
            target = (rec.fields.get("target_system", 0), rec.fields.get("target_component", 0))
        if not for_us(*target):
            return
        replies = self.missions.handle(rec, station, t_s)
        if replies is not None:
            self.urgent.extend(replies)
        elif isinstance(rec, CommandLong):
            self._command(rec, station, t_s)
        elif isinstance(rec, ParamSet):
            self._param_set(rec)
        elif isinstance(rec, ParamRequestList):
            self._param_stream = deque(range(len(self.params)))
        elif isinstance(rec, ParamRequestRead):
            self._param_read(rec)
        elif isinstance(rec, SetPositionTargetLocalNed):
            self.position_target = rec
        elif isinstance(rec, FileTransfer):
            nak = ftp_refusal(rec.payload)
            if nak is not None:
                self.urgent.append(FileTransfer(nak, *station))
        elif isinstance(rec, OtherMessage) and rec.name == "COMMAND_INT":
            self._command(command_from_int(rec.fields), station, t_s)
        elif isinstance(rec, OtherMessage) and rec.name == "SET_MODE":
            # SET_MODE has no acknowledgement: a refusal is said in words.
            self._mode_request(rec.fields.get("base_mode", 0), rec.fields.get("custom_mode"), 0.0, t_s,
                               from_float=False)

    def _stream(self, rec, t_s: float) -> None:
        """The messages that are not addressed to the vehicle alone: heartbeats, the pilot's
        input, HIL samples."""
        if isinstance(rec, Heartbeat):
            if rec.type == MAV_TYPE_GCS:
                self._events(self.failsafes.gcs_heartbeat(t_s))
        elif isinstance(rec, ManualControl):
            if rec.target in (0, VEHICLE_SYSTEM):
                self.pilot = ManualControl(int(clamp(rec.x, -1000, 1000)), int(clamp(rec.y, -1000, 1000)),
                                           int(clamp(rec.z, 0, 1000)), int(clamp(rec.r, -1000, 1000)),
                                           rec.buttons, rec.target)
                self._events(self.failsafes.pilot_input(t_s))
        elif self.hil_sensors:
            self._hil_sensor(rec, t_s)

    # --- commands -------------------------------------------------------------------------

    def _command(self, cmd: CommandLong, station: tuple[int, int], t_s: float) -> None:
        p = cmd.params
        follow = []
        if cmd.command == MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] == 1.0:
                result = self.arm(t_s)
            elif p[0] == 0.0:
                self.disarm("Disarmed by GCS")
                result = MAV_RESULT_ACCEPTED
            else:
                self._text(MAV_SEVERITY_WARNING, f"Arm/disarm refused: param1 {p[0]:g} not 1 or 0")
                result = MAV_RESULT_DENIED
        elif cmd.command == MAV_CMD_DO_SET_MODE:
            result = self._mode_request(p[0], p[1], p[2], t_s, from_float=True)
        elif cmd.command == MAV_CMD_DO_SET_RELAY:
            result = self._set_relay(p[0], p[1])
        elif (answer := self.gcs.command(cmd)) is not None:
            result, follow = answer
        else:
            result = MAV_RESULT_UNSUPPORTED
            if cmd.command not in self._unsupported_seen:
                self._unsupported_seen.add(cmd.command)
                self._text(MAV_SEVERITY_NOTICE, f"Command {cmd.command} not supported")
        self.urgent.append(CommandAck(cmd.command, result, *station))
        self.urgent.extend(follow)  # a requested message follows its ACK

    def _set_relay(self, relay: float, on: float) -> int:
        """DO_SET_RELAY 0: the lights, on only while armed (no lights on the emulated plant)."""
        if relay != 0.0 or on not in (0.0, 1.0):
            self._text(MAV_SEVERITY_WARNING, "Relay command refused: only relay 0 (lights) 0/1")
            return MAV_RESULT_DENIED
        if not self.armed and on == 1.0:
            self._text(MAV_SEVERITY_WARNING, "Lights refused: disarmed")
            return MAV_RESULT_DENIED
        self.lights = on == 1.0
        return MAV_RESULT_ACCEPTED

    def _mode_request(self, base, custom, sub, t_s: float, *, from_float: bool) -> int:
        whole = isinstance(base, (int, float)) and math.isfinite(base) and base == int(base) and 0 <= base < 256
        if not whole or not int(base) & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            words = _float_words(base) if from_float else f"{base}"
            self._text(MAV_SEVERITY_WARNING, f"Mode change refused: base mode {words} not custom")
            return MAV_RESULT_DENIED
        if sub != 0.0:
            self._text(MAV_SEVERITY_WARNING, f"Mode change refused: sub mode {_float_words(sub)}")
            return MAV_RESULT_DENIED
        return self._set_mode(custom, t_s)

    def _set_mode(self, custom, t_s: float) -> int:
        try:
            mode = int(custom) if custom is not None and float(custom) == int(custom) else None
        except (TypeError, ValueError, OverflowError):
            mode = None
        if mode not in MODE_NAMES:
            self._text(MAV_SEVERITY_WARNING, f"Mode change refused: unknown mode {custom}")
            return MAV_RESULT_DENIED
        if mode in POSITION_MODES and self.sim is None:
            self._text(MAV_SEVERITY_WARNING, f"Mode {MODE_NAMES[mode]} refused: no position source")
            return MAV_RESULT_DENIED
        if mode != self.custom_mode:
            self.custom_mode = mode
            note = "" if mode in self.controllers else " (no controller yet: neutral)"
            self._text(MAV_SEVERITY_INFO, f"Mode {MODE_NAMES[mode]}{note}")
        return MAV_RESULT_ACCEPTED

    # --- parameters -----------------------------------------------------------------------

    def _param_value(self, name: str) -> ParamValue:
        # Integer parameters travel C-cast: their value as a float, their type as it is.
        spec = self.params.specs[name]
        return ParamValue(name, self.params[name], spec.mav_type, len(self.params), self.params.index(name))

    def _param_read(self, req: ParamRequestRead) -> None:
        name = req.param_id
        if req.param_index >= 0:
            if req.param_index < len(self.params):
                name = self.params.names[req.param_index]
            else:
                self._text(MAV_SEVERITY_WARNING, f"no parameter with index {req.param_index}")
                return
        if name in self.params:
            self.urgent.append(self._param_value(name))
        else:
            self._text(MAV_SEVERITY_WARNING, f"unknown parameter {name}")

    def _param_set(self, req: ParamSet) -> None:
        name = req.param_id
        reason = self.params.set(name, req.value)
        if name not in self.params:
            self._text(MAV_SEVERITY_WARNING, reason or f"unknown parameter {name}")
            return
        if reason is not None:
            self._text(MAV_SEVERITY_WARNING, reason)
        self.urgent.append(self._param_value(name))  # the new value, or the old one when refused

    @property
    def param_stream_pending(self) -> bool:
        return bool(self._param_stream)

    def next_param(self) -> ParamValue | None:
        if not self._param_stream:
            return None
        return self._param_value(self.params.names[self._param_stream.popleft()])
