// The onboard laws of rov_hil/control/autopilot.py that a board without positioning can fly:
// MANUAL (firmware_sim's manual_demands), STABILIZE (heading hold), ALT_HOLD (heading and
// depth hold), SURFACE. PID with boundary layer and output deadzone (rov_hil/control/pid.py).
#pragma once
#include <stdint.h>

enum {
    MODE_STABILIZE = 0, MODE_ALT_HOLD = 2, MODE_AUTO = 3, MODE_GUIDED = 4, MODE_SURFACE = 9,
    MODE_POSHOLD = 16, MODE_MANUAL = 19,
};

struct PidGains { float kp, ki, kd, limit, boundary, deadzone, integral_limit; };

// The seconds since a law's previous update, 0 on its first and at most 0.5 (a law stepped
// again after a pause must not integrate the pause): the laws' dt, as pid.py's and
// steering.py's.
struct StepClock {
    bool have_t;
    uint32_t last_ms;
    void reset() { have_t = false; }
    float step_s(uint32_t now_ms) {
        float dt = 0.0f;
        if (have_t) {
            dt = (now_ms - last_ms) * 0.001f;
            if (dt > 0.5f) dt = 0.5f;
        }
        last_ms = now_ms;
        have_t = true;
        return dt;
    }
};

class Pid {
public:
    PidGains g;
    float integral;
    StepClock clock;
    void reset() { integral = 0.0f; clock.reset(); }
    float update(uint32_t now_ms, float error, float error_rate);
};

struct Pilot { int16_t x, y, z, r; };  // MANUAL_CONTROL, clamped

struct Nav { float depth_m, depth_rate_m_s, yaw_rad, yaw_rate_rad_s; };

// rov_hil/control/steering.py: the main pair within a switching budget. The surge demand is
// rounded to off or full with memory (a sigma-delta on the common mode), and heading is held
// by single timed corrections, each one thruster switched for the time that sets the yaw
// rate which coasts onto the target. Outputs in {-1, 0, 1}.
struct SteeringParams {
    float band_rad, lead_s, min_gap_s, surge_cycle_s;
    // Fixed in the model (SteeringParams' defaults): AMC ROV-IV's coasting and thrust.
    float coast_a_rad, coast_b_s_rad, max_rate_rad_s, yaw_accel_rad_s2, min_pulse_s, max_pulse_s;
    float early_edge;  // share of the surge hysteresis from which a fine correction brings the edge forward
    // A steady yaw torque while surging (a weak thruster): the share of the surge the stronger
    // thruster is held off (+ starboard, - port), and how fast the trim is learnt from the
    // heading error while surging (0: fixed). rov_hil/law/steering.py's _trim.
    float trim, trim_ki;
    float trim_kp;  // the trim's share per rad of heading error after the lead, while surging
};

class TimedSteering {
public:
    SteeringParams p;
    int8_t surge_level;
    float surge_error_s;
    StepClock clock;
    bool pulsing_ever, pulsed_ever;
    uint32_t pulse_start_ms, last_pulse_ms;
    float pulse_width_s;
    int8_t pulse_dir;
    uint32_t corrections;
    // A correction carried by a surge edge: one thruster (0 port, 1 starboard, -1 none) keeps
    // its old level for lag_width_s after the edge.
    int8_t lag_index, lag_level;
    bool lagging_ever;
    uint32_t lag_start_ms;
    float lag_width_s;
    uint32_t edge_corrections;
    // The trim's sigma-delta: the stronger thruster held off, its memory, and the trim learnt.
    bool trim_off;
    float trim_error_s, trim_learned;

    void reset();
    // Power-on: the trim learnt is forgotten (a spin, a pilot's turn or a mode change resets
    // the steering but keeps it: it is the vehicle's, not the manoeuvre's).
    void forget_trim() { trim_learned = 0.0f; }
    void update(uint32_t now_ms, float surge_demand, float heading_error_rad, float yaw_rate_rad_s, float *port,
                float *stbd);

private:
    int8_t surge(float dt, float demand, bool early);
    int8_t trim_held_off(float dt, int8_t level, float error, float lead_error);
    float still_to_turn(float rate) const;
};

struct AutopilotGains {
    float depth_kp, depth_ki, depth_kd, depth_band_m, depth_deadzone;
    float hdg_kp, hdg_ki, hdg_kd, hdg_band_rad, hdg_deadzone;
    float surface_depth_m;
    float steer_timed, steer_band_rad, steer_lead_s, steer_gap_s, steer_surge_cycle_s, steer_turn_rad;
    float pivot_turn_rad;  // PD steering: beyond this heading error pivot on one thruster (0: never)
    float steer_trim, steer_trim_ki, steer_trim_kp;
};

void manual_demands(const Pilot &p, float out[3]);
void mix(float surge, float yaw, float *port, float *stbd);

class Autopilot {
public:
    Pid depth, heading;
    TimedSteering steering;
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
    void main_pair(uint32_t now_ms, const Nav &nav, float surge, float pilot_yaw, float *port, float *stbd);
    float surface_depth_m;
    bool timed;
    float turn_rad, pivot_rad;
};
