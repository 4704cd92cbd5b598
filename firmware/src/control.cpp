#include "control.h"
#include "util.h"
#include <math.h>

float Pid::update(uint32_t now_ms, float error, float error_rate) {
    float dt = clock.step_s(now_ms);
    float shaped;
    if (fabsf(error) <= g.boundary) shaped = 0.0f;
    else shaped = error > 0 ? error - g.boundary : error + g.boundary;
    if (g.ki > 0) {
        integral += error * dt;
        float cap = g.integral_limit / g.ki;
        integral = clampf(integral, -cap, cap);
    }
    float out = g.kp * shaped + g.ki * integral + g.kd * error_rate;
    if (fabsf(out) < g.deadzone) return 0.0f;
    return clampf(out, -g.limit, g.limit);
}

void manual_demands(const Pilot &p, float out[3]) {
    float x = clampf(p.x, -1000, 1000) / 1000.0f;
    float r = clampf(p.r, -1000, 1000) / 1000.0f;
    float z = clampf(p.z, 0, 1000);
    out[0] = clampf(x + r, -1, 1);
    out[1] = clampf(x - r, -1, 1);
    out[2] = clampf(-(z - 500.0f) / 500.0f, -1, 1);
}

void mix(float surge, float yaw, float *port, float *stbd) {
    surge = clampf(surge, -1, 1);
    yaw = clampf(yaw, -1, 1);
    float room = 1.0f - fabsf(yaw);
    surge = clampf(surge, -room, room);
    *port = surge + yaw;
    *stbd = surge - yaw;
}

void TimedSteering::reset() {
    surge_level = 0;
    surge_error_s = 0.0f;
    clock.reset();
    pulsing_ever = false;  // pulse_end = -inf
    pulsed_ever = false;   // last_pulse = -inf
    pulse_dir = 0;
    lag_index = -1;
    lag_level = 0;
    lagging_ever = false;  // lag_end = -inf
    edge_corrections = 0;
    trim_off = false;
    trim_error_s = 0.0f;  // the trim learnt is kept (forget_trim: power-on)
}

// One step of a two-state sigma-delta at `duty` (0..1): the integral of what was asked less
// what was given, clamped to +-2h, turns the state on above +edge and off below -edge.
static bool sigma_delta(float &error_s, bool on, float duty, float dt, float edge, float h) {
    error_s = clampf(error_s + (duty - (on ? 1.0f : 0.0f)) * dt, -2 * h, 2 * h);
    if (!on && error_s > edge) return true;
    if (on && error_s < -edge) return false;
    return on;
}

int8_t TimedSteering::trim_held_off(float dt, int8_t level, float error, float lead_error) {
    // The main thruster held off this tick while surging (0 port, 1 starboard, -1 none): the
    // stronger one, by a sigma-delta at duty 1 - |trim| whose hysteresis is a quarter of the
    // gap between corrections. Astern the same thruster is the stronger, but holding it off
    // turns the other way: the learning's sign follows the surge. trim_kp steers finely with the
    // same cycling, on the error the lead predicts.
    float trim = 0.0f;
    if (level != 0) {
        trim_learned = clampf(trim_learned + p.trim_ki * error * (float)level * dt, -0.6f, 0.6f);
        trim = clampf(p.trim + trim_learned + p.trim_kp * lead_error * (float)level, -0.9f, 0.9f);
    }
    if (trim == 0.0f) {  // not surging, or nothing to trim
        trim_off = false;
        trim_error_s = 0.0f;
        return -1;
    }
    float h = (p.min_gap_s > p.min_pulse_s ? p.min_gap_s : p.min_pulse_s) / 4.0f;
    trim_off = !sigma_delta(trim_error_s, !trim_off, 1.0f - fabsf(trim), dt, h, h);
    if (!trim_off) return -1;
    return trim > 0 ? 1 : 0;
}

int8_t TimedSteering::surge(float dt, float demand, bool early) {
    float d = clampf(demand, -1, 1);
    if (fabsf(d) >= 0.97f) {
        surge_error_s = 0.0f;
        return d > 0 ? 1 : -1;
    }
    if (fabsf(d) <= 0.03f) {
        surge_error_s = 0.0f;
        return 0;
    }
    int8_t sign = d > 0 ? 1 : -1;
    if (surge_level != 0 && surge_level != sign) {
        surge_level = 0;
        surge_error_s = 0.0f;
    }
    float h = p.surge_cycle_s / 8.0f;  // sigma-delta hysteresis: one cycle at d = 0.5 is 8 h
    float edge = early ? p.early_edge * h : h;  // a fine correction waiting brings the edge forward
    return sigma_delta(surge_error_s, surge_level != 0, fabsf(d), dt, edge, h) ? sign : 0;
}

float TimedSteering::still_to_turn(float rate) const {
    // Coasting yaw: the heading still gained from a rate r is A ln(1 + B |r|), after the lead.
    return rate * p.lead_s + copysignf(p.coast_a_rad * logf(1.0f + p.coast_b_s_rad * fabsf(rate)), rate);
}

void TimedSteering::update(uint32_t now_ms, float surge_demand, float error, float rate, float *port, float *stbd) {
    float dt = clock.step_s(now_ms);
    // Trimmed surging: the trim's ripple turns the vehicle back within its cycle, no coast to
    // rest follows, so the corrections see the lead alone.
    float lead_error = error - rate * p.lead_s;
    bool trimmed = surge_level != 0 && (p.trim != 0.0f || p.trim_ki > 0.0f || p.trim_kp > 0.0f);
    float predicted = trimmed ? lead_error : error - still_to_turn(rate);
    // The rate whose coast ends on the target (capped), and the change that sets it.
    float e = error - rate * p.lead_s;
    float x = fabsf(e) / p.coast_a_rad;
    if (x > 20.0f) x = 20.0f;
    float mag = (expf(x) - 1.0f) / p.coast_b_s_rad;  // avr-libc has no expm1f/log1pf
    float wanted = copysignf(mag < p.max_rate_rad_s ? mag : p.max_rate_rad_s, e);
    float change = wanted - rate;
    bool pulse_over = !pulsing_ever || (now_ms - pulse_start_ms) * 0.001f >= pulse_width_s;
    // A correction finer than a minimum pulse is wanted: the surge's edge is brought forward
    // and carries it (rov_hil/control/steering.py).
    bool fine = pulse_over && fabsf(predicted) > p.band_rad && fabsf(change) / p.yaw_accel_rad_s2 < p.min_pulse_s;
    int8_t old_surge = surge_level;
    surge_level = surge(dt, surge_demand, fine);
    if (pulse_over) {
        pulse_dir = 0;
        bool gap_ok = !pulsed_ever || (now_ms - last_pulse_ms) * 0.001f >= p.min_gap_s;
        if (fabsf(predicted) > p.band_rad && gap_ok) {
            float pulse = change;
            float width = fabsf(pulse) / p.yaw_accel_rad_s2;
            if (width < p.min_pulse_s && pulse * predicted > 0) {
                // The smallest pulse gives more than is wanted: make it only when the heading
                // it leads to is nearer the target than the one we are heading for.
                float after = rate + copysignf(p.yaw_accel_rad_s2 * p.min_pulse_s, pulse);
                if (fabsf(error - still_to_turn(after)) >= fabsf(predicted)) pulse = 0.0f;
            }
            if (pulse * predicted > 0) {
                width = clampf(width, p.min_pulse_s, p.max_pulse_s);
                pulse_dir = pulse > 0 ? 1 : -1;
                pulse_start_ms = now_ms;
                pulse_width_s = width;
                pulsing_ever = true;
                last_pulse_ms = now_ms;
                pulsed_ever = true;
                corrections++;
            }
        }
    }
    if (surge_level != old_surge && pulse_dir == 0 && fabsf(predicted) > p.band_rad && change * predicted > 0) {
        // The surge edge carries the correction, no operation added: the thruster that should
        // push less (on the way up) or more (on the way down) keeps its old level for the time
        // the rate change needs. Turning right wants port above starboard.
        bool right = change > 0;
        lag_index = surge_level > old_surge ? (right ? 1 : 0) : (right ? 0 : 1);
        lag_level = old_surge;
        lag_start_ms = now_ms;
        float w = fabsf(change) / p.yaw_accel_rad_s2;
        lag_width_s = w < p.max_pulse_s ? w : p.max_pulse_s;
        lagging_ever = true;
        edge_corrections++;
    }
    if (pulse_dir || !lagging_ever || (now_ms - lag_start_ms) * 0.001f >= lag_width_s) lag_index = -1;
    float s = (float)surge_level;
    float pt = s, sb = s;
    int8_t off = trim_held_off(dt, surge_level, error, lead_error);
    if (off >= 0 && lag_index < 0 && pulse_dir == 0) {
        if (off == 1) sb = 0.0f;
        else pt = 0.0f;
    }
    if (lag_index == 0) pt = (float)lag_level;
    else if (lag_index == 1) sb = (float)lag_level;
    if (pulse_dir) {
        // Turning right (positive yaw) wants port > starboard: drop starboard when surging
        // ahead, run port when coasting (and mirror for reverse surge).
        bool right = pulse_dir > 0;
        if (surge_level > 0) {
            if (right) sb = 0.0f;
            else pt = 0.0f;
        } else if (surge_level < 0) {
            if (right) pt = 0.0f;
            else sb = 0.0f;
        } else {
            pt = right ? 1.0f : 0.0f;
            sb = right ? 0.0f : 1.0f;
        }
    }
    *port = pt;
    *stbd = sb;
}

void Autopilot::set_gains(const AutopilotGains &a) {
    PidGains d = {a.depth_kp, a.depth_ki, a.depth_kd, 1.0f, a.depth_band_m, a.depth_deadzone, 0.3f};
    PidGains h = {a.hdg_kp, a.hdg_ki, a.hdg_kd, 1.0f, a.hdg_band_rad, a.hdg_deadzone, 0.3f};
    depth.g = d;
    heading.g = h;
    surface_depth_m = a.surface_depth_m;
    timed = a.steer_timed >= 0.5f;
    turn_rad = a.steer_turn_rad;
    pivot_rad = a.pivot_turn_rad;
    steering.p.band_rad = a.steer_band_rad;
    steering.p.lead_s = a.steer_lead_s;
    steering.p.min_gap_s = a.steer_gap_s;
    steering.p.surge_cycle_s = a.steer_surge_cycle_s;
    steering.p.coast_a_rad = 0.377f;
    steering.p.coast_b_s_rad = 4.0f;
    steering.p.max_rate_rad_s = 0.8f;
    steering.p.yaw_accel_rad_s2 = 4.4f;
    steering.p.min_pulse_s = 0.05f;
    steering.p.max_pulse_s = 0.4f;
    steering.p.early_edge = 0.3f;
    steering.p.trim = a.steer_trim;
    steering.p.trim_ki = a.steer_trim_ki;
    steering.p.trim_kp = a.steer_trim_kp;
}

void Autopilot::main_pair(uint32_t now_ms, const Nav &nav, float surge, float pilot_yaw, float *port, float *stbd) {
    if (!timed || fabsf(pilot_yaw) > 0.05f) {
        if (fabsf(pilot_yaw) > 0.05f) {
            steering.reset();
        } else if (pivot_rad > 0) {
            float error = wrap_pi(heading_target - nav.yaw_rad);
            if (fabsf(error) > pivot_rad) {
                // Far off: pivot on one thruster at full (no reversing relay moves); the law
                // takes over again within the angle.
                heading.reset();
                *port = error > 0 ? 1.0f : 0.0f;
                *stbd = error > 0 ? 0.0f : 1.0f;
                return;
            }
        }
        mix(surge, heading_demand(now_ms, nav, pilot_yaw), port, stbd);
        return;
    }
    float error = wrap_pi(heading_target - nav.yaw_rad);
    if (fabsf(error) > turn_rad) {
        // Far off: spin on the spot at full; the timed corrections stop the spin on the heading.
        steering.reset();
        *port = error > 0 ? 1.0f : -1.0f;
        *stbd = -*port;
        return;
    }
    steering.update(now_ms, surge, error, nav.yaw_rate_rad_s, port, stbd);
}

void Autopilot::enter(const Nav &nav) {
    depth.reset();
    heading.reset();
    steering.reset();
    heading_target = nav.yaw_rad;
    depth_target = nav.depth_m;
    have_heading_target = have_depth_target = true;
}

float Autopilot::heading_demand(uint32_t now_ms, const Nav &nav, float pilot_yaw) {
    if (fabsf(pilot_yaw) > 0.05f) {
        // The pilot is turning: follow the stick, and hold wherever they stop.
        heading_target = nav.yaw_rad;
        heading.reset();
        return pilot_yaw;
    }
    float error = wrap_pi(heading_target - nav.yaw_rad);
    return heading.update(now_ms, error, -nav.yaw_rate_rad_s);
}

float Autopilot::depth_demand(uint32_t now_ms, const Nav &nav, float pilot_vertical) {
    if (fabsf(pilot_vertical) > 0.05f) {
        depth_target = nav.depth_m;
        depth.reset();
        return -pilot_vertical;
    }
    float error = depth_target - nav.depth_m;
    return depth.update(now_ms, error, -nav.depth_rate_m_s);
}

void Autopilot::update(uint8_t mode, uint32_t now_ms, const Nav &nav, const Pilot &pilot, float out[3]) {
    if ((int16_t)mode != last_mode) enter(nav);
    last_mode = mode;
    // autopilot.pilot_input: sticks in [-1, 1], vertical positive up.
    float forward = clampf(pilot.x / 1000.0f, -1, 1);
    float yaw = clampf(pilot.r / 1000.0f, -1, 1);
    float vertical = clampf((pilot.z - 500) / 500.0f, -1, 1);
    switch (mode) {
    case MODE_SURFACE:
        out[0] = out[1] = 0.0f;
        out[2] = nav.depth_m > surface_depth_m ? -1.0f : 0.0f;
        return;
    case MODE_STABILIZE:
        main_pair(now_ms, nav, forward, yaw, &out[0], &out[1]);
        out[2] = -vertical;
        return;
    case MODE_ALT_HOLD:
        main_pair(now_ms, nav, forward, yaw, &out[0], &out[1]);
        out[2] = depth_demand(now_ms, nav, vertical);
        return;
    default:
        out[0] = out[1] = out[2] = 0.0f;
    }
}
