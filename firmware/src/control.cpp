#include "control.h"
#include "util.h"
#include <math.h>

float Pid::update(uint32_t now_ms, float error, float error_rate) {
    float dt = 0.0f;
    if (have_t) {
        dt = (now_ms - last_ms) * 0.001f;
        if (dt > 0.5f) dt = 0.5f;
    }
    last_ms = now_ms;
    have_t = true;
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

void Autopilot::set_gains(const AutopilotGains &a) {
    PidGains d = {a.depth_kp, a.depth_ki, a.depth_kd, 1.0f, a.depth_band_m, a.depth_deadzone, 0.3f};
    PidGains h = {a.hdg_kp, a.hdg_ki, a.hdg_kd, 1.0f, a.hdg_band_rad, a.hdg_deadzone, 0.3f};
    depth.g = d;
    heading.g = h;
    surface_depth_m = a.surface_depth_m;
}

void Autopilot::enter(const Nav &nav) {
    depth.reset();
    heading.reset();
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
        mix(forward, heading_demand(now_ms, nav, yaw), &out[0], &out[1]);
        out[2] = -vertical;
        return;
    case MODE_ALT_HOLD:
        mix(forward, heading_demand(now_ms, nav, yaw), &out[0], &out[1]);
        out[2] = depth_demand(now_ms, nav, vertical);
        return;
    default:
        out[0] = out[1] = out[2] = 0.0f;
    }
}
