// The board's estimate of itself: attitude (the complementary filter), depth and its rate,
// and home, fed by whichever sensor source is active (sources.h).
#pragma once
#include <stdint.h>

#include "ahrs.h"

// Where the vehicle started, local NED: x = y = 0, z = the depth of the first pressure fix.
struct Home {
    bool set;
    float z_m;
    uint32_t t_us;
};

struct Navigation {
    Ahrs ahrs;
    DepthNav depth;
    uint32_t attitude_samples;  // attitude updates since boot: the mode laws run once per sample
    Home home;
};
extern Navigation navigation;

void nav_reset();
// One IMU sample (body axes); the filter's time constant and declination are the parameters'.
void nav_attitude_sample(float dt_s, const Vec3 &acc_m_s2, const Vec3 &gyro_rad_s, const Vec3 &mag_gauss,
                         bool have_mag);
void nav_pressure_sample(uint32_t now_ms, float pressure_hPa);
