"""The emulated firmware's state machine: what the Arduino/IMU board does with each message
and at each control step, independent of I/O and of wall time.

The runner (rov_hil.firmware_sim.runner) feeds it the bytes that arrived over the UART at a vehicle
time, calls step() at the model rate (200 Hz), and sends what it asks for: `urgent` records
(command replies, STATUSTEXT, SERVO_OUTPUT_RAW at a relay change, HEARTBEAT, SYS_STATUS),
due telemetry (telemetry()), and the parameter stream (next_param()).

Per-mode control: `controllers` maps an ArduSub custom mode to a function
(board, t_s) -> (port, starboard, vertical) demands in [-1, 1]. MANUAL maps the pilot's
MANUAL_CONTROL; the onboard autopilot (rov_hil.firmware_sim.autopilot) registers the others.
What the board does with each message is rov_hil.firmware_sim.protocol's (BoardProtocol).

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
from rov_hil.firmware_sim.missions import MAX_MISSION_ITEMS, MissionService
from rov_hil.firmware_sim.params import ParamTable
from rov_hil.firmware_sim.pilot import NEUTRAL_PILOT, Controller, manual_controller, neutral_controller
from rov_hil.firmware_sim.protocol import BoardProtocol
from rov_hil.firmware_sim.relay_ops import RelayOpsStore
from rov_hil.link.frame_codec import Codec, FrameParser
from rov_hil.model import RelayBank, Simulator, Vehicle, initial_state, plant_params, thrust_law
from rov_hil.model.simulator import vertical_relays
from rov_hil.sim.sensors import (
    G0_M_S2,
    SensorNoise,
    SensorSuite,
    TelemetryPlan,
    VehicleStatus,
    altitude,
    heartbeat,
    servo_output,
    vehicle_records,
)
from rov_hil.sim.warm import load_law
from rov_hil.telemetry import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_SEVERITY_CRITICAL,
    MAV_SEVERITY_INFO,
    MAV_SEVERITY_NOTICE,
    MAV_STATE_ACTIVE,
    MAV_STATE_CRITICAL,
    MAV_STATE_STANDBY,
    MODE_NAMES,
    MODES,
    VEHICLE_COMPONENT,
    VEHICLE_SYSTEM,
    Attitude,
    Heartbeat,
    HilSensor,
    HomePosition,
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

class Board(BoardProtocol):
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
        load_law(vehicle)  # before the first heartbeat: the vehicle clock must not wait for it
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
        # What a connecting ground station asks (AUTOPILOT_VERSION, HOME_POSITION, message rates).
        self.gcs = ConnectionAnswers(self)
        self.home_position = HomePosition(0.0, 0.0, START_DEPTH_M if not hil_sensors else 0.0)
        self.missions = MissionService(MAX_MISSION_ITEMS, self.autopilot.autopilot.set_mission, lambda: self.speed)
        self.lights = False  # DO_SET_RELAY 0 (the emulated plant has no lights to switch)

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
        self.lights = False
        self._relays_off()

    def register_controller(self, mode: int, controller: Controller) -> None:
        """Give a mode its controller: (board, t_s) -> (port, starboard, vertical) demands."""
        self.controllers[mode] = controller

    # --- parameters ---------------------------------------------------------------------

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
        if self.hil_sample is None:  # home: where the first sample says the vehicle is, as the board does
            self.home_position = replace(self.home_position, z_m=depth_from_pressure_m(rec.abs_pressure_hPa),
                                         time_usec=int(round(t_s * 1e6)))
        self.hil_sample = rec
        self.hil_sample_t_s = t_s
        self.hil_samples += 1

    # --- control step -------------------------------------------------------------------

    def step(self) -> None:
        """One 5 ms control tick at t_s: failsafes, the mode's controller, relays; then the
        plant advances to t_s + dt_s."""
        t = self.t_s
        p = self.params
        self.urgent.extend(self.missions.tick(t))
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
                             drop_rate_comm=min(10000, self.drop_rate_comm), sensors=sensors,
                             home_depth_m=self.home_position.z_m)

    def _hil_fresh(self) -> bool:
        return self.hil_sample_t_s is not None and self.t_s - self.hil_sample_t_s <= HIL_SENSOR_STALE_S

    # --- what a connecting ground station asks (rov_hil.firmware_sim.gcs) -------------------------

    def home(self) -> HomePosition:
        """Where the vehicle started, in the local NED frame of its position messages."""
        return self.home_position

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
            elif name == "ALTITUDE":
                depth = depth_from_pressure_m(sample.abs_pressure_hPa)
                out.append(altitude(int(round(self.t_s * 1e6)), depth, status.home_depth_m))
        return out


def _i16(v: float) -> int:
    return max(-32768, min(32767, int(round(v))))
