// The onboard laws of hil/control/autopilot.py that a board without positioning can fly:
// MANUAL (firmware_sim's manual_demands), STABILIZE (heading hold), ALT_HOLD (heading and
// depth hold), SURFACE. PID with boundary layer and output deadzone (hil/control/pid.py).
#pragma once
#include <stdint.h>

enum {
    MODE_STABILIZE = 0, MODE_ALT_HOLD = 2, MODE_AUTO = 3, MODE_GUIDED = 4, MODE_SURFACE = 9,
    MODE_POSHOLD = 16, MODE_MANUAL = 19,
};

struct PidGains { float kp, ki, kd, limit, boundary, deadzone, integral_limit; };

class Pid {
public:
    PidGains g;
    float integral;
    bool have_t;
    uint32_t last_ms;
    void reset() { integral = 0.0f; have_t = false; }
    float update(uint32_t now_ms, float error, float error_rate);
};

struct Pilot { int16_t x, y, z, r; };  // MANUAL_CONTROL, clamped

struct Nav { float depth_m, depth_rate_m_s, yaw_rad, yaw_rate_rad_s; };

struct AutopilotGains {
    float depth_kp, depth_ki, depth_kd, depth_band_m, depth_deadzone;
    float hdg_kp, hdg_ki, hdg_kd, hdg_band_rad, hdg_deadzone;
    float surface_depth_m;
};

void manual_demands(const Pilot &p, float out[3]);
void mix(float surge, float yaw, float *port, float *stbd);

class Autopilot {
public:
    Pid depth, heading;
    float heading_target, depth_target;
    bool have_heading_target, have_depth_target;
    int16_t last_mode;  // -1: none (enter on the next update)

    void reset() { last_mode = -1; }
    void set_gains(const AutopilotGains &g);
    // Demands (port, starboard, vertical); positive vertical pushes down.
    void update(uint8_t mode, uint32_t now_ms, const Nav &nav, const Pilot &pilot, float out[3]);

private:
    void enter(const Nav &nav);
    float heading_demand(uint32_t now_ms, const Nav &nav, float pilot_yaw);
    float depth_demand(uint32_t now_ms, const Nav &nav, float pilot_vertical);
    float surface_depth_m;
};
