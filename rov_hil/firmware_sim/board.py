"""The emulated firmware's state machine: what the Arduino/IMU board does with each message
and at each control step, independent of I/O and of wall time.

The runner (rov_hil.firmware_sim.runner) feeds it the bytes that arrived over the UART at a vehicle
time, calls step() at the model rate (200 Hz), and sends what it asks for: `urgent` records
(command replies, STATUSTEXT, SERVO_OUTPUT_RAW at a relay change, HEARTBEAT, SYS_STATUS),
due telemetry (telemetry()), and the parameter stream (next_param()).

Per-mode control: `controllers` maps an ArduSub custom mode to a function
(board, t_s) -> (port, starboard, vertical) demands in [-1, 1]. MANUAL maps the pilot's
MANUAL_CONTROL; every other mode of ROV-LINK.md is accepted and holds neutral until a
controller is registered for it (register_controller).

Two plants: the normal board runs the 6-DOF model (rov_hil.model.Simulator) and emulates its
sensors with rov_hil.sim.sensors (the same code as `hil sim`). With hil_sensors=True the
plant is off: the board reads HIL_SENSOR from the bridge on the PC, estimates its attitude
from those raw samples and reports them as the real electronics would, and only its relay
bank runs here.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import replace

from rov_hil.core.wear import OPS_PARAM_PREFIX
from rov_hil.firmware_sim.ahrs import ComplementaryAhrs
from rov_hil.firmware_sim.autopilot import OnboardAutopilot
from rov_hil.firmware_sim.board_params import NOISE_FIELDS, param_specs
from rov_hil.firmware_sim.failsafe import Failsafes
from rov_hil.firmware_sim.gcs import ConnectionAnswers, sensor_bits
from rov_hil.firmware_sim.params import ParamTable
from rov_hil.firmware_sim.pilot import NEUTRAL_PILOT, Controller, clamp, manual_controller, neutral_controller
from rov_hil.firmware_sim.relay_ops import RelayOpsStore
from rov_hil.link.mavlink_io import Codec, FrameParser
from rov_hil.link.mission_protocol import mission_to_items
from rov_hil.model import RelayBank, Simulator, Vehicle, initial_state, plant_params, thrust_law
from rov_hil.model.simulator import vertical_relays
from rov_hil.sim.sensors import (
    G0_M_S2,
    SensorNoise,
    SensorSuite,
    TelemetryPlan,
    VehicleStatus,
    heartbeat,
    servo_output,
    vehicle_records,
)
from rov_hil.telemetry import (
    GCS_COMPONENT,
    GCS_SYSTEM,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_PARAM_TYPE_REAL32,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_UNSUPPORTED,
    MAV_SEVERITY_CRITICAL,
    MAV_SEVERITY_INFO,
    MAV_SEVERITY_NOTICE,
    MAV_SEVERITY_WARNING,
    MAV_STATE_ACTIVE,
    MAV_STATE_CRITICAL,
    MAV_STATE_STANDBY,
    MAV_TYPE_GCS,
    MODE_NAMES,
    MODES,
    VEHICLE_COMPONENT,
    VEHICLE_SYSTEM,
    Attitude,
    CommandAck,
    CommandLong,
    Frame,
    Heartbeat,
    HilSensor,
    HomePosition,
    ManualControl,
    MissionItemInt,
    MissionRequestInt,
    MissionRequestList,
    OtherMessage,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    ParamValue,
    Record,
    ScaledImu,
    ScaledPressure2,
    SetPositionTargetLocalNed,
    StatusText,
    SysStatus,
    VfrHud,
    depth_from_pressure_m,
)

START_DEPTH_M = 1.0  # the plant starts at rest 1 m down, as `hil sim` does
AMPS_PER_THRUSTER = 4.0  # estimate of a running bilge-pump thruster's current
HIL_SENSOR_STALE_S = 0.5
# Sent at once rather than through the telemetry queue, so a full line never starves them.
URGENT_TELEMETRY = ("HEARTBEAT", "SYS_STATUS")
# With signing, these are still accepted unsigned (ROV-LINK.md: HEARTBEAT and data requests).
UNSIGNED_OK = frozenset({"HEARTBEAT", "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "REQUEST_DATA_STREAM"})

class Board:
    dt_s = 0.005  # 200 Hz control and plant step

    def __init__(self, vehicle: Vehicle, *, seed: int | None = 0, hil_sensors: bool = False, speed: float = 1.0,
                 signing_key: bytes | None = None, noise: SensorNoise | None = None,
                 relay_state: RelayOpsStore | None = None) -> None:
        self.vehicle = vehicle
        self.hil_sensors = hil_sensors
        self.speed = speed
        self.codec = Codec(VEHICLE_SYSTEM, VEHICLE_COMPONENT)
        if signing_key is not None:
            self.codec.enable_signing(signing_key, allow_unsigned=lambda name: name in UNSIGNED_OK)
        self.parser = FrameParser(self.codec)
        self.sensors = SensorSuite(vehicle, noise, seed)
        self.plan = TelemetryPlan(has_position=not hil_sensors)
        self.sim: Simulator | None
        if hil_sensors:
            self.sim = None
            self.relays = RelayBank(len(vehicle.thrusters), min_dwell_s=vehicle.min_dwell_s,
                                    switch_delay_s=vehicle.switch_delay_s, mode="synchronous",
                                    budget=vehicle.relay_budget)
            vertical_relays(self.relays, vehicle)
            self._t_s = 0.0
            self.ahrs = ComplementaryAhrs()
            self.hil_sample: HilSensor | None = None
            self.hil_sample_t_s: float | None = None
            self.hil_samples = 0
        else:
            self.sim = Simulator(vehicle, dt_s=self.dt_s, state=initial_state((0.0, 0.0, START_DEPTH_M)))
            self.relays = self.sim.relays
        self.armed = False
        self.custom_mode = MODES["MANUAL"]
        self.pilot = NEUTRAL_PILOT
        self.position_target: SetPositionTargetLocalNed | None = None
        self.failsafes = Failsafes()
        self.controllers: dict[int, Controller] = {MODES["MANUAL"]: manual_controller}
        self.params = ParamTable(param_specs(vehicle, speed, hil_sensors), check=self._cross_check,
                                 on_change=self._apply_param)
        # Lifetime relay operations: earlier power cycles' (the state file) plus this one's.
        self.relay_state = relay_state if relay_state is not None else RelayOpsStore(None)
        self._publish_relay_ops()
        self.urgent: list[Record] = []
        self._param_stream: deque[int] = deque()
        self._reported_levels = tuple(self.relays.levels)
        self._unsupported_seen: set[int] = set()
        self.on_speed: Callable[[float], None] | None = None
        self.drop_rate_comm = 0  # set by the runner: telemetry skipped, in 1/100 %
        self.handler_errors = 0
        self.model_resets = 0
        self._last_reset_text_s = -math.inf
        # Every mode but MANUAL flies through the onboard autopilot (rov_hil.control).
        self.autopilot = OnboardAutopilot(self)
        # What a connecting ground station asks (AUTOPILOT_VERSION, HOME_POSITION, the mission list).
        self.gcs = ConnectionAnswers(self)
        self.home_position = HomePosition(0.0, 0.0, START_DEPTH_M if not hil_sensors else 0.0)

    # --- clock --------------------------------------------------------------------------

    @property
    def t_s(self) -> float:
        return self.sim.t_s if self.sim is not None else self._t_s

    # --- input --------------------------------------------------------------------------

    def receive(self, data: bytes, t_s: float) -> None:
        """Bytes that arrived over the UART by t_s; never raises on bad input."""
        try:
            frames = self.parser.feed(data)
        except Exception:  # the parser is robust; this is belt and braces
            self.handler_errors += 1
            return
        for frame in frames:
            try:
                self.handle(frame, t_s)
            except Exception:
                self.handler_errors += 1

    def handle(self, frame: Frame, t_s: float) -> None:
        rec = frame.record
        if frame.src_system == VEHICLE_SYSTEM and frame.src_component == VEHICLE_COMPONENT:
            return  # our own echo
        replies = self.autopilot.handle(frame, t_s)
        if replies is not None:
            self.urgent.extend(replies)
            return
        if isinstance(rec, MissionRequestList):
            if self._for_us(rec.target_system, rec.target_component):
                self.urgent.extend(self.gcs.mission_request_list(rec))
            return
        if isinstance(rec, MissionRequestInt):
            if self._for_us(rec.target_system, rec.target_component):
                self.urgent.extend(self.gcs.mission_request(rec))
            return
        if isinstance(rec, Heartbeat):
            if rec.type == MAV_TYPE_GCS:
                self._events(self.failsafes.gcs_heartbeat(t_s))
        elif isinstance(rec, ManualControl):
            if rec.target in (0, VEHICLE_SYSTEM):
                self.pilot = ManualControl(int(clamp(rec.x, -1000, 1000)), int(clamp(rec.y, -1000, 1000)),
                                           int(clamp(rec.z, 0, 1000)), int(clamp(rec.r, -1000, 1000)),
                                           rec.buttons, rec.target)
                self._events(self.failsafes.pilot_input(t_s))
        elif isinstance(rec, CommandLong):
            if self._for_us(rec.target_system, rec.target_component):
                self._command(rec, t_s)
        elif isinstance(rec, ParamSet):
            if self._for_us(rec.target_system, rec.target_component):
                self._param_set(rec)
        elif isinstance(rec, ParamRequestList):
            if self._for_us(rec.target_system, rec.target_component):
                self._param_stream = deque(range(len(self.params)))
        elif isinstance(rec, ParamRequestRead):
            if self._for_us(rec.target_system, rec.target_component):
                self._param_read(rec)
        elif isinstance(rec, HilSensor):
            if self.hil_sensors:
                self._hil_sensor(rec, t_s)
        elif isinstance(rec, SetPositionTargetLocalNed):
            if self._for_us(rec.target_system, rec.target_component):
                self.position_target = rec
        elif isinstance(rec, OtherMessage) and rec.name == "SET_MODE":
            if rec.fields.get("target_system") in (0, VEHICLE_SYSTEM):
                self._set_mode(rec.fields.get("custom_mode"), t_s)

    @staticmethod
    def _for_us(system: int, component: int) -> bool:
        return system in (0, VEHICLE_SYSTEM) and component in (0, VEHICLE_COMPONENT)

    # --- commands -----------------------------------------------------------------------

    def _command(self, cmd: CommandLong, t_s: float) -> None:
        if cmd.command == MAV_CMD_COMPONENT_ARM_DISARM:
            p1 = cmd.params[0]
            if p1 == 1.0:
                result = self.arm(t_s)
            elif p1 == 0.0:
                self.disarm("Disarmed by GCS")
                result = MAV_RESULT_ACCEPTED
            else:
                self._text(MAV_SEVERITY_WARNING, f"Arm/disarm refused: param1 {p1:g} not 1 or 0")
                result = MAV_RESULT_DENIED
        elif cmd.command == MAV_CMD_DO_SET_MODE:
            result = self._set_mode(cmd.params[1], t_s)
        elif (answer := self.gcs.command(cmd)) is not None:
            result, replies = answer
            self.urgent.append(CommandAck(cmd.command, result))
            self.urgent.extend(replies)  # the requested message follows its ACK
            return
        else:
            result = MAV_RESULT_UNSUPPORTED
            if cmd.command not in self._unsupported_seen:
                self._unsupported_seen.add(cmd.command)
                self._text(MAV_SEVERITY_NOTICE, f"Command {cmd.command} not supported")
        self.urgent.append(CommandAck(cmd.command, result))

    def arm(self, t_s: float) -> int:
        if self.hil_sensors and (self.hil_sample_t_s is None or t_s - self.hil_sample_t_s > HIL_SENSOR_STALE_S):
            self._text(MAV_SEVERITY_CRITICAL, "Arm refused: no HIL_SENSOR (HIL bridge running?)")
            return MAV_RESULT_DENIED
        if not self.armed:
            self.armed = True
            self.pilot = NEUTRAL_PILOT
            self.failsafes.armed(t_s)
            self._text(MAV_SEVERITY_INFO, f"Armed in {MODE_NAMES.get(self.custom_mode, self.custom_mode)}")
        return MAV_RESULT_ACCEPTED

    def disarm(self, text: str | None = "Disarmed") -> None:
        if self.armed:
            self.armed = False
            if text:
                self._text(MAV_SEVERITY_INFO, text)
        self._relays_off()

    def _set_mode(self, custom, t_s: float) -> int:
        try:
            mode = int(custom) if custom is not None and float(custom) == int(custom) else None
        except (TypeError, ValueError, OverflowError):
            mode = None
        if mode not in MODE_NAMES:
            self._text(MAV_SEVERITY_WARNING, f"Mode change refused: unknown mode {custom}"[:50])
            return MAV_RESULT_DENIED
        if mode != self.custom_mode:
            self.custom_mode = mode
            note = "" if mode in self.controllers else " (no controller yet: neutral)"
            self._text(MAV_SEVERITY_INFO, f"Mode {MODE_NAMES[mode]}{note}")
        return MAV_RESULT_ACCEPTED

    def register_controller(self, mode: int, controller: Controller) -> None:
        """Give a mode its controller: (board, t_s) -> (port, starboard, vertical) demands."""
        self.controllers[mode] = controller

    # --- parameters ---------------------------------------------------------------------

    def _param_value(self, name: str) -> ParamValue:
        return ParamValue(name, self.params[name], MAV_PARAM_TYPE_REAL32, len(self.params), self.params.index(name))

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

    def _cross_check(self, table: ParamTable, name: str, value: float) -> str | None:
        if name == "RELAY_OFF_THR" and value > table["RELAY_ON_THR"]:
            return f"RELAY_OFF_THR={value:g} refused: > RELAY_ON_THR {table['RELAY_ON_THR']:g}"
        if name == "RELAY_ON_THR" and value < table["RELAY_OFF_THR"]:
            return f"RELAY_ON_THR={value:g} refused: < RELAY_OFF_THR {table['RELAY_OFF_THR']:g}"
        if name == "SIM_THR_DEADBAND" and value >= table["SIM_SUPPLY_V"]:
            return f"SIM_THR_DEADBAND={value:g} refused: >= SIM_SUPPLY_V"
        if name == "SIM_SUPPLY_V" and value <= table["SIM_THR_DEADBAND"]:
            return f"SIM_SUPPLY_V={value:g} refused: <= SIM_THR_DEADBAND"
        return None

    def _apply_param(self, name: str, value: float) -> None:
        rb = self.relays
        if name == "RELAY_MODE":
            rb.mode = "threshold" if value >= 0.5 else "synchronous"
        elif name == "RELAY_DWELL_S":
            rb.min_dwell_s = value
        elif name == "RELAY_ON_THR":
            rb.on_threshold = value
        elif name == "RELAY_OFF_THR":
            rb.off_threshold = value
        elif name == "SIM_SW_DELAY_S":
            rb.switch_delay_s = value
        elif name == "RELAY_CYCLE_S":
            rb.cycle_s = value
        elif self.autopilot.autopilot.set_parameter(name, value):
            pass
        elif name == "SIM_SPEED":
            self.speed = value
            if self.on_speed is not None:
                self.on_speed(value)
        elif name == "AHRS_TAU_S":
            self.ahrs.tau_s = value
        elif name in NOISE_FIELDS:
            self.sensors.noise = replace(self.sensors.noise, **{NOISE_FIELDS[name]: value})
        elif name.startswith("SENS_GYRB_"):
            bias = list(self.sensors.gyro_bias_rad_s)
            bias["XYZ".index(name[-1])] = value
            self.sensors.gyro_bias_rad_s = tuple(bias)
        elif name in ("SIM_SUPPLY_V", "SIM_THR_K", "SIM_THR_DEADBAND", "SIM_BUOYANCY_N") and self.sim is not None:
            field = {"SIM_SUPPLY_V": "supply_V", "SIM_THR_K": "k_N_per_V", "SIM_THR_DEADBAND": "deadband_V",
                     "SIM_BUOYANCY_N": "buoyancy_N"}[name]
            self.vehicle = replace(self.vehicle, **{field: value})
            self.sim.vehicle = self.vehicle
            self.sim.params = plant_params(self.vehicle)
            self.sim.law = thrust_law(self.vehicle)
            self.sim.supply_V = self.vehicle.supply_V

    # --- HIL sensors --------------------------------------------------------------------

    def _hil_sensor(self, rec: HilSensor, t_s: float) -> None:
        vals = (*rec.acc_m_s2, *rec.gyro_rad_s, *rec.mag_gauss, rec.abs_pressure_hPa)
        if not all(math.isfinite(v) for v in vals):
            return
        dt = (t_s - self.hil_sample_t_s) if self.hil_sample_t_s is not None else 0.0
        self.ahrs.update(max(0.0, min(dt, 0.1)), rec.acc_m_s2, rec.gyro_rad_s, rec.mag_gauss)
        self.hil_sample = rec
        self.hil_sample_t_s = t_s
        self.hil_samples += 1

    # --- control step -------------------------------------------------------------------

    def step(self) -> None:
        """One 5 ms control tick at t_s: failsafes, the mode's controller, relays; then the
        plant advances to t_s + dt_s."""
        t = self.t_s
        p = self.params
        self._events(self.failsafes.check(
            t, armed=self.armed, manual=self.custom_mode == MODES["MANUAL"],
            gcs_enabled=p["FS_GCS_ENABLE"] >= 0.5, gcs_timeout_s=p["FS_GCS_TIMEOUT"],
            pilot_enabled=p["FS_PILOT_INPUT"] >= 0.5, pilot_timeout_s=p["FS_PILOT_TIMEOUT"]))
        if self.armed:
            controller = self.controllers.get(self.custom_mode, neutral_controller)
            try:
                demands = controller(self, t)
            except Exception:
                self.handler_errors += 1
                demands = (0.0, 0.0, 0.0)
            if self.sim is not None:
                self.sim.set_demands(demands)
            else:
                self.relays.command(t, demands)
        else:
            self._relays_off()
        if self.sim is not None:
            try:
                self.sim.step()
            except FloatingPointError as exc:
                self.model_resets += 1
                self.sim.reset(initial_state((0.0, 0.0, START_DEPTH_M)), t + self.dt_s)
                # A fault that persists (a parameter the model cannot live with) would reset
                # every step: say so at most once a vehicle second, with the count.
                if t - self._last_reset_text_s >= 1.0:
                    self._last_reset_text_s = t
                    self._text(MAV_SEVERITY_CRITICAL, f"model reset x{self.model_resets}: {exc}"[:50])
        else:
            self._t_s = t + self.dt_s
        levels = tuple(self.relays.levels)
        if levels != self._reported_levels:
            self._reported_levels = levels
            self._publish_relay_ops()
            # Stamped with the tick's time: the relays switched at t, before the plant step.
            self.urgent.append(servo_output(levels, int(round(t * 1e6))))

    def _publish_relay_ops(self) -> None:
        """Lifetime operations into the read-only RLY_OPS_* parameters."""
        for relay, total in self.relay_state.totals(self.relays.operations).items():
            self.params.update_reading(OPS_PARAM_PREFIX + relay, total)

    def save_relay_ops(self) -> None:
        """Write the lifetime counts to the state file (the runner calls it now and then and at exit)."""
        self.relay_state.save(self.relays.operations)

    def _relays_off(self) -> None:
        if any(self.relays.levels):
            if self.sim is not None:
                self.sim.set_levels((0,) * len(self.relays.levels))
            else:
                self.relays.force(self.t_s, (0,) * len(self.relays.levels))

    def _events(self, events) -> None:
        for ev in events:
            severity = MAV_SEVERITY_CRITICAL if ev.kind in ("gcs", "pilot") else MAV_SEVERITY_NOTICE
            self._text(severity, ev.text)
            if ev.neutral:
                self.pilot = NEUTRAL_PILOT
            if ev.disarm:
                self.disarm(None)

    def _text(self, severity: int, text: str) -> None:
        self.urgent.append(StatusText(severity, text[:50]))  # STATUSTEXT.text is char[50]

    # --- telemetry ----------------------------------------------------------------------

    def status(self) -> VehicleStatus:
        sysstat = MAV_STATE_CRITICAL if self.failsafes.active else MAV_STATE_ACTIVE if self.armed else MAV_STATE_STANDBY
        st = self.parser.stats
        supply = self.vehicle.supply_V
        fresh = self.sim is not None or self._hil_fresh()
        sensors = sensor_bits(has_position=self.sim is not None, sensors_fresh=fresh, armed=self.armed,
                              custom_mode=self.custom_mode, prearm_ok=fresh)
        return VehicleStatus(self.armed, self.custom_mode, sysstat, supply,
                             current_A=sum(abs(lv) for lv in self.relays.levels) * AMPS_PER_THRUSTER,
                             errors_comm=min(65535, st.crc_errors + st.unknown_ids + st.signature_rejects),
                             drop_rate_comm=min(10000, self.drop_rate_comm), sensors=sensors)

    def _hil_fresh(self) -> bool:
        return self.hil_sample_t_s is not None and self.t_s - self.hil_sample_t_s <= HIL_SENSOR_STALE_S

    # --- what a connecting ground station asks (rov_hil.firmware_sim.gcs) -------------------------

    def home(self) -> HomePosition:
        """Where the vehicle started, in the local NED frame of its position messages."""
        return self.home_position

    def mission_items(self) -> list[MissionItemInt]:
        """The stored mission in its upload form, addressed to the ground station."""
        mission = self.autopilot.autopilot.mission
        if mission is None:
            return []
        return [replace(it, target_system=GCS_SYSTEM, target_component=GCS_COMPONENT)
                for it in mission_to_items(mission)]

    def plan_record(self, name: str) -> Record | None:
        """One message of the telemetry plan, as it would be sent now (REQUEST_MESSAGE)."""
        if self.sim is not None:
            records = vehicle_records([name], self.sim.snapshot(), self.status(), self.sensors)
        else:
            records = self._hil_records([name])
        return records[0] if records else None

    def telemetry(self) -> tuple[list[Record], list[Record]]:
        """Messages due now: (urgent ones: HEARTBEAT, SYS_STATUS; the rest of the plan)."""
        names = self.plan.due(self.t_s)
        if not names:
            return [], []
        if self.sim is not None:
            records = vehicle_records(names, self.sim.snapshot(), self.status(), self.sensors)
        else:
            records = self._hil_records(names)
        self.autopilot.observe(records, self.t_s)
        urgent = [r for r in records if isinstance(r, (Heartbeat, SysStatus))]
        normal = [r for r in records if not isinstance(r, (Heartbeat, SysStatus))]
        normal += self.autopilot.guidance_telemetry(self.t_s, self.custom_mode)
        return urgent, normal

    def _hil_records(self, names: list[str]) -> list[Record]:
        t_ms = int(round(self.t_s * 1000.0))
        status = self.status()
        sample = self.hil_sample
        fresh = sample is not None and self.t_s - (self.hil_sample_t_s or 0.0) <= HIL_SENSOR_STALE_S
        out: list[Record] = []
        for name in names:
            if name == "HEARTBEAT":
                out.append(heartbeat(status))
            elif name == "SYS_STATUS":
                out.append(SysStatus(self.sensors.supply_mV(status.supply_V), round(status.current_A * 100),
                                     status.errors_comm, status.drop_rate_comm, *status.sensors))
            elif name == "SERVO_OUTPUT_RAW":
                out.append(servo_output(self.relays.levels, int(round(self.t_s * 1e6))))
            elif not fresh:
                continue  # no sensor data: the board has nothing to report
            elif name == "ATTITUDE":
                a = self.ahrs
                out.append(Attitude(t_ms, a.roll, a.pitch, a.yaw, *a.rates))
            elif name == "SCALED_IMU":
                acc, gyro, mag = sample.acc_m_s2, sample.gyro_rad_s, sample.mag_gauss
                out.append(ScaledImu(t_ms, *(_i16(v / G0_M_S2 * 1000.0) for v in acc),
                                     *(_i16(v * 1000.0) for v in gyro), *(_i16(v * 1000.0) for v in mag)))
            elif name == "SCALED_PRESSURE2":
                temperature_cdegC = int(round(sample.temperature_degC * 100))
                out.append(ScaledPressure2(t_ms, sample.abs_pressure_hPa, 0.0, temperature_cdegC))
            elif name == "VFR_HUD":
                heading = round(math.degrees(self.ahrs.yaw)) % 360
                out.append(VfrHud(heading, -depth_from_pressure_m(sample.abs_pressure_hPa)))
        return out


def _i16(v: float) -> int:
    return max(-32768, min(32767, int(round(v))))
