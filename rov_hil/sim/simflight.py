"""Headless simulated flights: scripted relay programmes and replays of recorded flights.

The output is what the vehicle would report (the same sensor emulation and telemetry
plan as the emulated firmware), as a .tlog, or the true state as CSV.
"""

from __future__ import annotations

import csv
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from rov_hil.files import StagedFile
from rov_hil.link.flightlog import Flight, measured_state_at
from rov_hil.link.frame_codec import Codec
from rov_hil.link.tlog import TlogWriter
from rov_hil.model import Simulator, Vehicle, initial_state
from rov_hil.model.programmes import Programme
from rov_hil.progress import Progress
from rov_hil.sim.sensors import SensorNoise, SensorSuite, TelemetryPlan, VehicleStatus, servo_output, vehicle_records
from rov_hil.telemetry import MAV_STATE_ACTIVE, MODES, VEHICLE_COMPONENT, VEHICLE_SYSTEM, Record

LevelsSource = Callable[[float], tuple[int, int, int]]


class FlightSink:
    """Where a simulated flight goes: a .tlog of vehicle messages or a CSV of true state.

    Written under a temporary name beside `path` and renamed onto it by close() (commit):
    a flight that fails leaves nothing, and a file it replaces stays whole until then."""

    def __init__(self, path: str | Path, t0_wall_s: float | None = None) -> None:
        self.path = Path(path)
        self.is_csv = self.path.suffix.lower() == ".csv"
        self.t0_wall_usec = int((t0_wall_s if t0_wall_s is not None else time.time()) * 1e6)
        self.records = 0
        self._staged = StagedFile(self.path)
        if self.is_csv:
            self._file = open(self._staged.tmp, "w", newline="")
            self._csv = csv.writer(self._file)
            self._csv.writerow(["t_s", "north_m", "east_m", "down_m", "roll_rad", "pitch_rad", "yaw_rad",
                                "u_m_s", "v_m_s", "w_m_s", "p_rad_s", "q_rad_s", "r_rad_s",
                                "port", "starboard", "vertical", "thrust_port_N", "thrust_starboard_N",
                                "thrust_vertical_N"])
        else:
            self._tlog = TlogWriter(self._staged.tmp)
            self._codec = Codec(VEHICLE_SYSTEM, VEHICLE_COMPONENT)

    def messages(self, t_s: float, records: list[Record]) -> None:
        if self.is_csv:
            return
        stamp = self.t0_wall_usec + int(t_s * 1e6)
        for rec in records:
            self._tlog.write(self._codec.encode(rec), stamp)
            self.records += 1

    def state(self, sim: Simulator) -> None:
        if not self.is_csv:
            return
        s = sim.snapshot()
        self._csv.writerow([f"{s.t_s:.3f}", *(f"{c:.5f}" for c in s.position_ned_m), *(f"{c:.5f}" for c in s.euler_rad),
                            *(f"{c:.5f}" for c in s.nu), *s.relay_levels, *(f"{c:.4f}" for c in s.thrust_N)])
        self.records += 1

    def close(self, *, commit: bool = True) -> None:
        """Close the file; commit: put it in place (else it is removed: the flight failed)."""
        if self.is_csv:
            self._file.close()
        else:
            self._tlog.close()
        if commit:
            self._staged.commit()
        else:
            self._staged.discard()


Controller = Callable[[float, list[Record]], tuple[float, float, float]]


def fly(
    vehicle: Vehicle,
    levels_source: LevelsSource | None,
    duration_s: float,
    out: str | Path | None,
    *,
    seed: int | None = 0,
    noise: SensorNoise | None = None,
    state0: list[float] | None = None,
    t0_s: float = 0.0,
    supply_source: Callable[[float], float] | None = None,
    has_position: bool = True,
    label: str = "simulating",
    controller: Controller | None = None,
    mode: str = "MANUAL",
    observer: Callable[[Simulator], None] | None = None,
    relay_cycle_s: float | None = None,
    relay_mode: str = "synchronous",
    level_changes: Sequence[tuple[float, tuple[int, ...]]] | None = None,
    relays_at_start: tuple[Sequence[int], Sequence[int], Sequence[float | None]] | None = None,
    stop: Callable[[float], bool] | None = None,
) -> int:
    """Fly for duration_s and write `out` (None: nothing written); return what was written:
    records of a .tlog, rows of a .csv (without `out`: the records the vehicle would report).

    Open loop, relay levels come from levels_source(t). Closed loop, `controller(t, records)`
    sees the same noisy messages the vehicle reports, at 50 Hz, and returns continuous
    demands for the relay bank (the onboard autopilot's view of the world).
    A replay gives `level_changes` instead: (time, levels) stamped anywhere, each commanded
    at exactly its time (the contacts follow the switch delay later, inside a step if that
    is where it falls, and SERVO_OUTPUT_RAW carries the same stamp); `relays_at_start`
    (contacts, levels, commanded_s) starts between a command and its contacts.
    `stop(t)`, asked at every 50 Hz tick, ends the flight early when it returns True.
    """
    sim = Simulator(vehicle, state=state0 if state0 is not None else initial_state((0.0, 0.0, 1.0)),
                    relay_cycle_s=relay_cycle_s, relay_mode=relay_mode)
    sim.t_s = t0_s
    if relays_at_start is not None:
        sim.relays.restore(*relays_at_start)
        sim._forced = True
    changes = sorted(level_changes or [], key=lambda c: c[0])
    next_change = 0
    change_stamp_us: int | None = None
    sensors = SensorSuite(vehicle, noise, seed)
    plan = TelemetryPlan(has_position=has_position)
    sink = FlightSink(out) if out is not None else None
    steps = int(round(duration_s / sim.dt_s))
    sample_every = max(1, int(round(0.02 / sim.dt_s)))  # 50 Hz, the fastest telemetry
    last_levels = sim.relays.levels
    records_out = 0
    custom_mode = MODES.get(mode, MODES["MANUAL"])
    flown = False
    try:
        with Progress(label, steps) as bar:
            for i in range(steps + 1):
                t = sim.t_s
                if levels_source is not None:
                    wanted = levels_source(t)
                    if wanted != sim.relays.levels:
                        sim.set_levels(wanted)
                if supply_source is not None:
                    sim.supply_V = supply_source(t)
                levels = sim.relays.levels
                tick = i % sample_every == 0
                if tick or levels != last_levels:
                    snap = sim.snapshot()
                    names = plan.due(t) if tick else []
                    batch: list[Record] = []
                    if levels != last_levels and ("SERVO_OUTPUT_RAW" not in names or change_stamp_us is not None):
                        # A replayed change goes out with its own stamp, even when the periodic
                        # report is also due (that one carries the step's time).
                        stamp = change_stamp_us if change_stamp_us is not None else int(round(t * 1e6))
                        batch.append(servo_output(levels, stamp))
                    change_stamp_us = None
                    if names:
                        status = VehicleStatus(True, custom_mode, MAV_STATE_ACTIVE, sim.supply_V,
                                               current_A=sum(abs(x) for x in levels) * 4.0)
                        batch += vehicle_records(names, snap, status, sensors)
                    if sink is not None:
                        sink.messages(t, batch)
                        if tick:
                            sink.state(sim)
                    records_out += len(batch)
                    if controller is not None and tick:
                        sim.set_demands(controller(t, batch))
                last_levels = levels
                if observer is not None and tick:
                    observer(sim)
                if stop is not None and tick and stop(t):
                    break
                while next_change < len(changes) and changes[next_change][0] < t + sim.dt_s:
                    at, wanted = changes[next_change]
                    next_change += 1
                    if tuple(wanted) != sim.relays.levels:
                        sim.set_levels(wanted, at_s=max(at, t))
                        change_stamp_us = int(round(max(at, t) * 1e6))
                if i < steps:
                    sim.step()
                if i % 200 == 0:
                    bar.update(i)
        flown = True
    finally:
        if sink is not None:
            sink.close(commit=flown)
    return sink.records if sink is not None else records_out


def fly_programme(vehicle: Vehicle, prog: Programme, duration_s: float, out, **kw) -> int:
    """Fly a scripted relay programme from rest at 1 m depth."""
    return fly(vehicle, prog.levels_at, duration_s, out, label=f"simulating {prog.name}", **kw)


def replay(vehicle: Vehicle, flight: Flight, out, *, seed: int | None = 0, noise: SensorNoise | None = None) -> int:
    """Fly a recorded flight's relay states and supply voltage through the model.

    Starts from the flight's first measured state, on the flight's own vehicle clock, so the
    output lines up sample for sample with the recording.
    """
    import numpy as np

    from rov_hil.link.flightlog import supply_at

    if len(flight.attitude) == 0 or len(flight.servo) == 0:
        missing = "ATTITUDE" if len(flight.attitude) == 0 else "SERVO_OUTPUT_RAW"
        raise ValueError(f"{flight.source}: cannot replay, the log has no {missing} messages")
    t0 = float(max(flight.attitude.t_s[0], flight.servo.t_s[0]))
    t1 = float(flight.attitude.t_s[-1])
    state0 = measured_state_at(flight, t0)

    def supply(t: float) -> float:
        return float(supply_at(flight, np.array([t]), vehicle.supply_V)[0])

    start, changes = replay_schedule(flight, t0, vehicle.switch_delay_s)
    return fly(vehicle, None, t1 - t0, out, seed=seed, noise=noise if noise is not None else SensorNoise.ideal(),
               state0=state0, t0_s=t0, supply_source=supply, has_position=flight.position is not None,
               label="replaying", level_changes=changes, relays_at_start=start)


def replay_schedule(flight: Flight, t0_s: float, switch_delay_s: float):
    """The relays of a recorded flight for a replay from t0_s: where the contacts and the
    commanded levels are at t0_s (a command in the last switch delay is still on its way),
    and every later change with its own stamp."""
    import numpy as np

    from rov_hil.link.flightlog import levels_at

    t, lv = flight.servo.t_s, flight.servo.values.astype(int)
    changed = np.concatenate([[True], np.any(lv[1:] != lv[:-1], axis=1)])
    ct, cl = t[changed], lv[changed]
    levels = tuple(int(v) for v in levels_at(flight, np.array([t0_s]))[0])
    contacts = tuple(int(v) for v in levels_at(flight, np.array([t0_s - switch_delay_s]))[0]) \
        if t0_s - switch_delay_s >= t[0] else levels
    commanded: list[float | None] = []
    for k in range(len(levels)):
        own = ct[(ct <= t0_s) & (ct > t0_s - switch_delay_s)]
        rows = cl[(ct <= t0_s) & (ct > t0_s - switch_delay_s)]
        hit = [float(a) for a, r in zip(own, rows) if r[k] == levels[k]]
        commanded.append(hit[0] if hit and contacts[k] != levels[k] else None)
    later = [(float(a), tuple(int(x) for x in r)) for a, r in zip(ct, cl) if a > t0_s]
    return (contacts, levels, commanded), later
