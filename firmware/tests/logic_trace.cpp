// The firmware's attitude filter and mode laws as a filter on stdin/stdout, so the Python
// tests can hold them against rov_hil/firmware_sim/ahrs.py and rov_hil/control/autopilot.py:
//   T TAU_S DECLINATION_RAD                      set the filter's constants
//   A DT AX AY AZ GX GY GZ MX MY MZ              -> ROLL PITCH YAW        (Ahrs::update)
//   C MODE T_MS DEPTH DEPTH_RATE YAW YAW_RATE X Z R  -> PORT STBD VERTICAL (Autopilot::update,
//                                                  the default gains of the parameter table)
//   M X Z R                                      -> PORT STBD VERTICAL (manual_demands: MANUAL)
#include <stdio.h>
#include "ahrs.h"
#include "control.h"

int main() {
    Ahrs a;
    a.reset();
    a.tau_s = 0.5f;
    a.declination_rad = 0.0f;
    Autopilot ap;
    ap.reset();
    ap.steering.forget_trim();
    AutopilotGains g = {4.0f, 0.0f, 3.0f, 0.02f, 0.08f, 4.0f, 0.0f, 0.6f, 0.015f, 0.04f, 0.1f,
                        1.0f, 0.035f, 0.2f, 0.576f, 10.8f, 0.25f, 0.0f, 0.0f, 0.0f, 0.0f};
    char line[512];
    // "G STEER_TIMED": the PD path (0) or the timed corrections (1).
    (void)line;
    ap.set_gains(g);
    while (fgets(line, sizeof(line), stdin)) {
        if (line[0] == 'G') {
            // G DEPTH_KP DEPTH_KI DEPTH_KD DEPTH_BAND_M DEPTH_DEADZONE HDG_KP HDG_KI HDG_KD
            //   HDG_BAND_RAD HDG_DEADZONE SURFACE_DEPTH_M STEER_TIMED STEER_BAND_RAD STEER_LEAD_S
            //   STEER_GAP_S STEER_SURGE_CYC STEER_TURN_RAD PIVOT_TURN_RAD STEER_TRIM STEER_TRIM_KI
            //   STEER_TRIM_KP
            if (sscanf(line + 1, "%f %f %f %f %f %f %f %f %f %f %f %f %f %f %f %f %f %f %f %f %f", &g.depth_kp,
                       &g.depth_ki, &g.depth_kd, &g.depth_band_m, &g.depth_deadzone, &g.hdg_kp, &g.hdg_ki, &g.hdg_kd,
                       &g.hdg_band_rad, &g.hdg_deadzone, &g.surface_depth_m, &g.steer_timed, &g.steer_band_rad,
                       &g.steer_lead_s, &g.steer_gap_s, &g.steer_surge_cycle_s, &g.steer_turn_rad,
                       &g.pivot_turn_rad, &g.steer_trim, &g.steer_trim_ki, &g.steer_trim_kp) != 21)
                return 2;
            ap.set_gains(g);
        } else if (line[0] == 'T') {
            sscanf(line + 1, "%f %f", &a.tau_s, &a.declination_rad);
        } else if (line[0] == 'A') {
            float dt;
            Vec3 f, w, m;
            if (sscanf(line + 1, "%f %f %f %f %f %f %f %f %f %f", &dt, &f.x, &f.y, &f.z, &w.x, &w.y, &w.z, &m.x, &m.y,
                       &m.z) != 10)
                return 2;
            a.update(dt, f, w, m, true);
            printf("%.7g %.7g %.7g\n", a.roll, a.pitch, a.yaw);
        } else if (line[0] == 'M') {
            int x, z, r;
            if (sscanf(line + 1, "%d %d %d", &x, &z, &r) != 3) return 2;
            Pilot p = {(int16_t)x, 0, (int16_t)z, (int16_t)r};
            float d[3];
            manual_demands(p, d);
            printf("%.7g %.7g %.7g\n", d[0], d[1], d[2]);
        } else if (line[0] == 'C') {
            unsigned mode;
            unsigned long t;
            Nav nav;
            int x, z, r;
            if (sscanf(line + 1, "%u %lu %f %f %f %f %d %d %d", &mode, &t, &nav.depth_m, &nav.depth_rate_m_s, &nav.yaw_rad,
                       &nav.yaw_rate_rad_s, &x, &z, &r) != 9)
                return 2;
            Pilot p = {(int16_t)x, 0, (int16_t)z, (int16_t)r};
            float d[3];
            ap.update((uint8_t)mode, (uint32_t)t, nav, p, d);
            printf("%.7g %.7g %.7g\n", d[0], d[1], d[2]);
        }
    }
    return 0;
}
