#include "nav.h"

#include "hal.h"
#include "params.h"
#include "util.h"

Navigation navigation;

static void apply_params(Ahrs &a) {
    a.tau_s = g_param[P_AHRS_TAU_S];
    a.declination_rad = g_param[P_AHRS_DECL_DEG] * (PI_F / 180.0f);
}

void nav_reset() {
    navigation.ahrs.reset();
    apply_params(navigation.ahrs);
    navigation.depth.reset();
}

void nav_attitude_sample(float dt_s, const Vec3 &acc, const Vec3 &gyro, const Vec3 &mag, bool have_mag) {
    apply_params(navigation.ahrs);
    navigation.ahrs.update(dt_s, acc, gyro, mag, have_mag);
    navigation.attitude_samples++;
}

void nav_pressure_sample(uint32_t now_ms, float pressure_hPa) {
    navigation.depth.update(now_ms, depth_from_pressure_m(pressure_hPa));
    Home &h = navigation.home;
    if (!h.set) {
        h.set = true;
        h.z_m = navigation.depth.depth_m;
        h.t_us = hal::micros();
    }
}
