"""The compiled loop of a batch flight: N vehicles, each with its own sensors, onboard law,
relay bank, thrust law and RK4, advanced tick by tick (rov_hil.sim.batch sets them up).

Per vehicle it is `hil sim`'s flight (rov_hil.sim.simflight.fly) step for step, in its order:
at each 50 Hz tick the due messages are measured (the law's sensors, the vehicle's own noise
stream), the navigation filter takes them, the mode's law gives the demands and the task's
metrics take the true track; then, at every 5 ms step, the relay bank is commanded, its
contacts act (a contact change inside a step cuts the step into pieces, as the Simulator
does), the thrust law and lag give the force, and one RK4 step follows. The relays and the
law run vehicle by vehicle; the RK4 runs in its own loop across vehicles, on columns.
"""

from __future__ import annotations

import math

import numpy as np

from rov_hil.core.attitude import yaw_of
from rov_hil.core.depth import depth_from_pressure_m
from rov_hil.core.floats import hypot, wrap
from rov_hil.core.jit import inlined, jitable, kernel
from rov_hil.core.thrust import thrust_N as _thrust_N
from rov_hil.law import autopilot, navigation, relays, sensors
from rov_hil.model._compiled import rk4_batch
from rov_hil.model.dynamics import rotation_elements
from rov_hil.model.thrusters import lag_piece as _lag_piece
from rov_hil.model.thrusters import lagged as _lagged

thrust_N, lagged, lag_piece = inlined(_thrust_N), inlined(_lagged), inlined(_lag_piece)  # into the step's body

# the due table's columns: the messages that draw noise or feed the navigation, in plan order
ATTITUDE, SCALED_IMU, SCALED_PRESSURE2, LOCAL_POSITION_NED, SYS_STATUS = range(5)
# the noise table's columns: rov_hil.sim.sensors.SensorNoise's fields, in order
ACCEL, GYRO, MAG, ATT, PRESS, POS, VEL, VOLT = range(8)
# tasks: what the metrics measure
SURVEY, HEADING_HOLD, DEPTH_HOLD, NO_METRICS = range(4)
# the fields the onboard law reads: the heading and yaw rate of ATTITUDE, the position and
# ground velocity of LOCAL_POSITION_NED (the others' noise is drawn, not computed)
_ATTITUDE_READ = (False, False, True, False, False, True, False, False, False)
_POSITION_READ = (True, True, False, True, True, False, False, False, False)
_NONE_READ = (False, False, False, False, False, False, False, False, False)

METRICS_DTYPE = np.dtype([
    ("outside_last", "i8"),  # hold tasks: the last tick the error was outside the band (-1: none)
    ("steady_n", "i8"), ("steady_abs", "f8"), ("steady_sq", "f8"),  # ... and its steady-state sums
    ("started", "b1"), ("leg", "i8"),  # survey: the track reached the first waypoint; the lane it is on
    ("xte_n", "i8"), ("xte_sq", "f8"), ("xte_max", "f8"), ("depth_sq", "f8"),
    ("end_t_s", "f8"),  # survey: when the track ended its latest lane (NaN: none yet)
    ("ops_end", "i8", 6), ("changes_end", "i8"),  # relay operations and level changes then
    ("ops_last", "i8", 6), ("changes_last", "i8"),  # ... and at the last tick flown
    ("diverged", "b1"),  # the state became non-finite (the vehicle's figures are NaN)
])


@jitable
def _record_ops(b, m, last):
    """The bank's operations per relay and level changes so far, into the metrics record."""
    ops = m.ops_last if last else m.ops_end
    n = 0
    for c in range(b.channels):
        ops[2 * c] = b.en_ops[c]
        ops[2 * c + 1] = b.rev_ops[c]
        n += b.switches[c]
    if last:
        m.changes_last = n
    else:
        m.changes_end = n


@jitable
def _survey_row(m, wps, t_s, north, east, down):
    """One row of the true track into rov_hil.control.mission.survey_errors' sums."""
    if not m.started:
        if np.hypot(north - wps[0, 0], east - wps[0, 1]) < wps[0, 4]:
            m.started = True
        else:
            return
    while m.leg < wps.shape[0] - 1:
        a, b = m.leg, m.leg + 1
        alpha = math.atan2(wps[b, 1] - wps[a, 1], wps[b, 0] - wps[a, 0])
        length = hypot(wps[b, 1] - wps[a, 1], wps[b, 0] - wps[a, 0])
        rn, re = north - wps[a, 0], east - wps[a, 1]
        along = rn * math.cos(alpha) + re * math.sin(alpha)
        if along >= length - wps[b, 4] * 0.5:
            m.leg += 1
            m.end_t_s = t_s
            continue
        xte = -rn * math.sin(alpha) + re * math.cos(alpha)
        m.xte_n += 1
        m.xte_sq += xte * xte
        m.xte_max = max(m.xte_max, abs(xte))
        m.depth_sq += (down - wps[b, 2]) * (down - wps[b, 2])
        return


@jitable
def _hold_row(m, k, t_s, err, band, steady_after_s):
    if abs(err) > band:
        m.outside_last = k
    if t_s > steady_after_s:
        m.steady_n += 1
        m.steady_abs += abs(err)
        m.steady_sq += err * err


@jitable
def _measure(k, t_s, X, j, due, rng, sig, bias, nav, supply):
    """The tick's due messages of vehicle j, measured and taken by its navigation filter;
    returns the true heading."""
    yaw = yaw_of(X[3, j], X[4, j], X[5, j], X[6, j])
    if due[k, ATTITUDE]:
        a = sensors.attitude(rng, sig[j, ATT], sig[j, GYRO], 0.0, 0.0, yaw, X[10, j], X[11, j], X[12, j],
                             bias[j, 0], bias[j, 1], bias[j, 2], _ATTITUDE_READ)
        navigation.attitude(nav, a[2], a[5])
    if due[k, SCALED_IMU]:  # it feeds nothing onboard; its noise is drawn in turn
        sensors.imu(rng, sig[j, ACCEL], sig[j, GYRO], sig[j, MAG], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                    0.0, 0.0, 0.0, _NONE_READ)
    if due[k, SCALED_PRESSURE2]:
        navigation.depth(nav, t_s, depth_from_pressure_m(sensors.pressure_hPa(rng, sig[j, PRESS], X[2, j], True)))
    if due[k, LOCAL_POSITION_NED]:
        r00, r01, r02, r10, r11, r12, _, _, _ = rotation_elements(X[3, j], X[4, j], X[5, j], X[6, j])
        u, v, w = X[7, j], X[8, j], X[9, j]
        p = sensors.position(rng, sig[j, POS], sig[j, VEL], X[0, j], X[1, j], 0.0, r00 * u + r01 * v + r02 * w,
                             r10 * u + r11 * v + r12 * w, 0.0, _POSITION_READ)
        navigation.position(nav, p[0], p[1], p[3], p[4])
    if due[k, SYS_STATUS]:
        sensors.supply_V(rng, sig[j, VOLT], supply[j], False)
    return yaw


@jitable
def _step_thrust(b, j, now_us, step_us, dt, supply, k, dead, ratio, gains, tc, decay, mean_gain, thrust, out):
    """Vehicle j's contacts at now_us and each thruster's mean force over the step into out
    (rov_hil.model.simulator.Simulator.step: the lag's exact mean, in pieces where a contact
    changes inside the step)."""
    relays.contacts_at(b, now_us)
    nthr = out.shape[0]
    end_us = now_us + step_us
    cuts = 0
    for c in range(nthr):
        for i in range(b.pending[c]):
            if now_us < b.pending_us[c, i] < end_us:
                cuts += 1
    if cuts == 0:
        for c in range(nthr):
            g = thrust_N(b.contact[c] * supply[j], k[j], dead[j], ratio[j], gains[c, j])
            if tc[j] > 0.0:
                out[c], thrust[c, j] = lagged(thrust[c, j], g, decay[j], mean_gain[j])
            else:
                out[c] = thrust[c, j] = g
        return
    edges = np.empty(cuts + 2, dtype=np.int64)
    edges[0] = now_us
    n = 1
    for c in range(nthr):
        for i in range(b.pending[c]):
            t = b.pending_us[c, i]
            if now_us < t < end_us:
                edges[n] = t
                n += 1
    edges[n] = end_us
    inner = np.unique(edges[1:n])  # the cut times, sorted, each once
    level = np.empty(nthr, dtype=np.int64)
    for c in range(nthr):
        level[c] = b.contact[c]
        out[c] = 0.0
    start = now_us
    for p in range(inner.shape[0] + 1):
        stop = inner[p] if p < inner.shape[0] else end_us
        for c in range(nthr):
            for i in range(b.pending[c]):
                if b.pending_us[c, i] == start:
                    level[c] = b.pending_level[c, i]
        h = (stop - start) / 1e6
        for c in range(nthr):
            g = thrust_N(level[c] * supply[j], k[j], dead[j], ratio[j], gains[c, j])
            if tc[j] > 0.0:
                integral, thrust[c, j] = lag_piece(thrust[c, j], g, h, tc[j])
                out[c] += integral
            else:
                out[c] += g * h
        start = stop
    for c in range(nthr):
        if tc[j] <= 0.0:
            thrust[c, j] = thrust_N(level[c] * supply[j], k[j], dead[j], ratio[j], gains[c, j])
        out[c] = out[c] / dt


@kernel
def fly_ticks(k0, k1, steps_per_tick, step_us, due, task, mode, pilot, wps, band, steady_after_s, target,
              X, PT, CO, current, tether, k, dead, ratio, gains, supply, tc, decay, mean_gain,
              alloc, thrust, banks, aps, P, navs, rngs, sig, bias, demands, metrics, track):
    """Ticks k0 .. k1 - 1 of the flight, and the steps after each but the last tick of the
    flight, in place; returns the state (X or the buffer the last RK4 step wrote). `track`
    (ticks, 5, N) takes t, north, east, down, yaw at every tick, or is None."""
    n = X.shape[1]
    Y = np.empty_like(X)  # RK4 writes the next state here, then the two swap
    nthr = alloc.shape[1]
    dt = step_us / 1e6
    tau = np.empty((6, n))
    step_N = np.empty(nthr)
    last_tick = due.shape[0] - 1
    for kk in range(k0, k1):
        t = (kk * steps_per_tick * step_us) / 1e6
        for j in range(n):
            m = metrics[j]
            if m.diverged:
                continue
            yaw = _measure(kk, t, X, j, due, rngs[j], sig, bias, navs[j], supply)
            nav = navigation.state(navs[j], t)
            port, stbd, vertical = autopilot.update(aps[j], P[j], mode, nav, pilot, wps)
            demands[j, 0], demands[j, 1], demands[j, 2] = port, stbd, vertical
            if track is not None:
                track[kk, 0, j], track[kk, 1, j], track[kk, 2, j] = t, X[0, j], X[1, j]
                track[kk, 3, j], track[kk, 4, j] = X[2, j], yaw
            if task == SURVEY:
                leg = m.leg
                _survey_row(m, wps, t, X[0, j], X[1, j], X[2, j])
                if m.leg != leg:  # a lane ended: the operations so far (the last lane's end counts)
                    _record_ops(banks[j], m, False)
            elif task == HEADING_HOLD:
                _hold_row(m, kk, t, math.degrees(wrap(yaw - target)), band, steady_after_s)
            elif task == DEPTH_HOLD:
                _hold_row(m, kk, t, X[2, j] - target, band, steady_after_s)
            if kk == last_tick:
                _record_ops(banks[j], m, True)
        if kk == last_tick:
            break
        for s in range(steps_per_tick):
            now_us = (kk * steps_per_tick + s) * step_us
            ts = now_us / 1e6
            for j in range(n):
                b = banks[j]
                relays.command(b, ts, demands, j)
                _step_thrust(b, j, now_us, step_us, dt, supply, k, dead, ratio, gains, tc, decay, mean_gain,
                             thrust, step_N)
                for r in range(6):
                    acc = 0.0
                    for c in range(nthr):
                        acc += alloc[r, c] * step_N[c]
                    tau[r, j] = acc
            rk4_batch(Y, X, PT, CO, tau, current, tether, dt)
            X, Y = Y, X
        for j in range(n):
            if not metrics[j].diverged:
                for i in range(13):
                    if not math.isfinite(X[i, j]):
                        metrics[j].diverged = True
                        X[:, j] = 0.0
                        X[3, j] = 1.0
                        break
    return X


@kernel
def fly_levels(levels, which, step_us, every, X, PT, CO, current, tether, k, dead, ratio, gains, supply, tc, decay,
               mean_gain, alloc, thrust, banks, distance, max_depth):
    """Open-loop relay programmes: levels (steps, P, n_thr) forced on each vehicle's bank at
    every step (vehicle j flies programme which[j]), as Simulator.set_levels then step do;
    the relay chain, thrust law, lag and RK4 after. distance (N) and max_depth (N) take the
    horizontal path at every `every` steps (the 50 Hz track) and the deepest point, in
    place; returns the final state."""
    n = X.shape[1]
    Y = np.empty_like(X)
    nthr = alloc.shape[1]
    dt = step_us / 1e6
    tau = np.empty((6, n))
    step_N = np.empty(nthr)
    last_n, last_e = X[0].copy(), X[1].copy()
    steps = levels.shape[0]
    for s in range(steps):
        now_us = s * step_us
        ts = now_us / 1e6
        for j in range(n):
            b = banks[j]
            relays.force(b, ts, levels[s], which[j])
            _step_thrust(b, j, now_us, step_us, dt, supply, k, dead, ratio, gains, tc, decay, mean_gain, thrust,
                         step_N)
            for r in range(6):
                acc = 0.0
                for c in range(nthr):
                    acc += alloc[r, c] * step_N[c]
                tau[r, j] = acc
        rk4_batch(Y, X, PT, CO, tau, current, tether, dt)
        X, Y = Y, X
        if (s + 1) % every == 0 or s == steps - 1:
            for j in range(n):
                distance[j] += hypot(X[0, j] - last_n[j], X[1, j] - last_e[j])
                last_n[j], last_e[j] = X[0, j], X[1, j]
                max_depth[j] = max(max_depth[j], X[2, j])
    return X
