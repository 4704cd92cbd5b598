"""The request-and-reply half of the vehicle link: heartbeat wait, commands, arming, modes,
MANUAL_CONTROL and the parameter protocol, each a bounded wait on VehicleLink.wait_for.

A mixin, so the port, reconnect and framing logic (vehicle_link.py) and the protocol
conversations (here) read apart while a consumer still sees one VehicleLink.
"""

from __future__ import annotations

import time

from rov_hil.errors import UserError
from rov_hil.telemetry import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_TYPE_GCS,
    MODES,
    CommandAck,
    CommandLong,
    Frame,
    Heartbeat,
    ManualControl,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    ParamValue,
    StatusText,
)


class LinkTimeout(UserError):
    """The vehicle did not answer in time (no COMMAND_ACK, no PARAM_VALUE, no heartbeat)."""


def _int16(v) -> int:
    return max(-32768, min(32767, int(round(v))))


class VehicleRequests:
    """Request-and-reply helpers; the class using it provides wait_for, send, parser, port,
    path, baud, target_system/target_component and _rtt."""

    # --- convenience --------------------------------------------------------------------

    def wait_heartbeat(self, timeout_s: float = 5.0) -> Heartbeat:
        """The vehicle's first heartbeat; a one-line UserError when none comes."""
        frame = self.wait_for(lambda f: isinstance(f.record, Heartbeat) and f.record.type != MAV_TYPE_GCS, timeout_s)
        if frame is not None:
            return frame.record  # type: ignore[return-value]
        st = self.parser.stats
        rx = getattr(self.port, "rx_bytes", 0)
        network = getattr(self.port, "silence_hint", None)  # a network port (rov_hil.link.network)
        if rx and (st.frames == 0 or st.bad_bytes > rx // 2):
            what = "no valid MAVLink frame" if st.frames == 0 else f"{100 * st.bad_bytes // rx} % unreadable"
            if network is not None:
                raise LinkTimeout(f"only unreadable data on {self.path} ({rx} bytes, {what} in {timeout_s:g} s): "
                                  "is it MAVLink that comes there?")
            raise LinkTimeout(
                f"only unreadable data on {self.path} at {self.baud} baud ({rx} bytes, {what} "
                f"in {timeout_s:g} s): wrong --baud? (ROV-LINK.md's default is 115200)")
        if st.frames:
            raise LinkTimeout(f"MAVLink on {self.path} but no vehicle heartbeat within {timeout_s:g} s "
                              f"({st.frames} frames from something else): wrong board?")
        if network is not None:
            raise LinkTimeout(f"no heartbeat from a vehicle on {self.path} within {timeout_s:g} s: {network()}")
        raise LinkTimeout(f"no heartbeat from a vehicle on {self.path} within {timeout_s:g} s, nothing received "
                          "(wrong board, firmware not running, or wrong --baud?)")

    def command(self, command: int, params=(0.0,) * 7, *, timeout_s: float = 2.0, retries: int = 1) -> CommandAck:
        """COMMAND_LONG to the vehicle and its COMMAND_ACK (round trip kept for health())."""
        p = tuple(float(v) for v in params) + (0.0,) * (7 - len(params))
        for attempt in range(retries + 1):
            sent_at = [0.0]

            def _send(attempt=attempt, sent_at=sent_at):
                sent_at[0] = time.monotonic()
                self.send(CommandLong(command, p[:7], self.target_system, self.target_component, attempt))

            frame = self.wait_for(lambda f: isinstance(f.record, CommandAck) and f.record.command == command,
                                  timeout_s, before=_send)
            if frame is not None:
                self._rtt = time.monotonic() - sent_at[0]
                return frame.record  # type: ignore[return-value]
        raise LinkTimeout(f"no COMMAND_ACK for command {command} within {timeout_s:g} s ({retries + 1} tries)")

    def arm(self, *, timeout_s: float = 2.0) -> CommandAck:
        """MAV_CMD_COMPONENT_ARM_DISARM param1 = 1; check ack.result == MAV_RESULT_ACCEPTED."""
        return self.command(MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), timeout_s=timeout_s)

    def disarm(self, *, timeout_s: float = 2.0) -> CommandAck:
        return self.command(MAV_CMD_COMPONENT_ARM_DISARM, (0.0,), timeout_s=timeout_s)

    def set_mode(self, name: str, *, timeout_s: float = 2.0) -> CommandAck:
        """MAV_CMD_DO_SET_MODE with ArduSub's custom mode for `name` (MANUAL, ALT_HOLD, ...)."""
        key = name.strip().upper()
        if key not in MODES:
            raise UserError(f"unknown mode {name!r}; modes: {', '.join(MODES)}")
        return self.command(MAV_CMD_DO_SET_MODE, (float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(MODES[key])),
                            timeout_s=timeout_s)

    def manual_control(self, x: float, y: float, z: float, r: float, buttons: int = 0) -> None:
        """MANUAL_CONTROL (ArduSub: x, r in -1000..1000; z 0..1000, 500 neutral; y unused)."""
        self.send(ManualControl(_int16(x), _int16(y), _int16(z), _int16(r), int(buttons) & 0xFFFF,
                                self.target_system))

    def param_get(self, name: str, *, timeout_s: float = 2.0, retries: int = 2) -> ParamValue:
        for _ in range(retries + 1):
            frame = self.wait_for(
                lambda f: self._param_reply(f, name), timeout_s,
                before=lambda: self.send(ParamRequestRead(name, -1, self.target_system, self.target_component)))
            if frame is not None:
                return self._param_result(frame, name)
        raise LinkTimeout(f"no PARAM_VALUE for {name} within {timeout_s:g} s")

    def param_set(self, name: str, value: float, *, timeout_s: float = 2.0, retries: int = 2) -> ParamValue:
        """PARAM_SET and the vehicle's PARAM_VALUE reply: the new value, or the old one when
        the vehicle refused the set (it then also says why in a STATUSTEXT)."""
        for _ in range(retries + 1):
            frame = self.wait_for(
                lambda f: self._param_reply(f, name), timeout_s,
                before=lambda: self.send(ParamSet(name, float(value), target_system=self.target_system,
                                                  target_component=self.target_component)))
            if frame is not None:
                return self._param_result(frame, name)
        raise LinkTimeout(f"no PARAM_VALUE for {name} within {timeout_s:g} s")

    @staticmethod
    def _param_reply(f: Frame, name: str) -> bool:
        r = f.record
        if isinstance(r, ParamValue):
            return r.param_id == name
        return isinstance(r, StatusText) and r.text.startswith(f"unknown parameter {name}")

    @staticmethod
    def _param_result(frame: Frame, name: str) -> ParamValue:
        if isinstance(frame.record, StatusText):
            raise UserError(f"the vehicle has no parameter {name}")
        return frame.record  # type: ignore[return-value]

    def param_list(self, *, timeout_s: float = 10.0) -> dict[str, ParamValue]:
        """Every parameter of the vehicle (PARAM_REQUEST_LIST; gaps re-read by index)."""
        got: dict[int, ParamValue] = {}
        count = [None]

        def collect(f: Frame) -> bool:
            r = f.record
            if isinstance(r, ParamValue) and r.param_index >= 0:
                got[r.param_index] = r
                count[0] = r.param_count
                return count[0] is not None and len(got) >= count[0]
            return False

        deadline = time.monotonic() + timeout_s
        self.wait_for(collect, min(timeout_s, 3.0),
                      before=lambda: self.send(ParamRequestList(self.target_system, self.target_component)))
        while (count[0] is None or len(got) < count[0]) and time.monotonic() < deadline:
            missing = [i for i in range(count[0] or 0) if i not in got]
            if count[0] is None:  # nothing at all yet: ask again
                self.wait_for(collect, min(2.0, deadline - time.monotonic()),
                              before=lambda: self.send(ParamRequestList(self.target_system, self.target_component)))
                continue
            for i in missing[:10]:
                self.send(ParamRequestRead("", i, self.target_system, self.target_component))
            self.wait_for(collect, min(1.0, max(0.0, deadline - time.monotonic())))
        if count[0] is None or len(got) < count[0]:
            raise LinkTimeout(f"parameter list incomplete after {timeout_s:g} s: "
                              f"{len(got)} of {count[0] if count[0] is not None else '?'}")
        return {p.param_id: p for _, p in sorted(got.items())}
