#include "ahrs.h"
#include "util.h"
#include <math.h>

float tilt_roll(const Vec3 &f) { return atan2f(-f.y, -f.z); }
float tilt_pitch(const Vec3 &f) { return atan2f(f.x, sqrtf(f.y * f.y + f.z * f.z)); }

float yaw_from_mag(const Vec3 &m, float roll, float pitch, float declination_rad) {
    float cr = cosf(roll), sr = sinf(roll), cp = cosf(pitch), sp = sinf(pitch);
    // Undo roll then pitch: level-frame components of the measured field.
    float y1 = cr * m.y - sr * m.z;
    float z2 = sr * m.y + cr * m.z;
    float x1 = cp * m.x + sp * z2;
    return wrap_pi(atan2f(-y1, x1) + declination_rad);
}

void Ahrs::reset() {
    roll = pitch = yaw = 0.0f;
    rates.x = rates.y = rates.z = 0.0f;
    initialised = false;
}

// The heading of the level-frame field, given the sines and cosines of roll and pitch.
static float yaw_from_mag_sc(const Vec3 &m, float cr, float sr, float cp, float sp, float declination_rad) {
    float y1 = cr * m.y - sr * m.z;
    float z2 = sr * m.y + cr * m.z;
    float x1 = cp * m.x + sp * z2;
    return wrap_pi(atan2f(-y1, x1) + declination_rad);
}

void Ahrs::update(float dt_s, const Vec3 &acc, const Vec3 &gyro, const Vec3 &mag, bool have_mag) {
    float roll_a = tilt_roll(acc), pitch_a = tilt_pitch(acc);
    rates = gyro;
    if (!initialised) {
        roll = roll_a;
        pitch = pitch_a;
        yaw = have_mag ? yaw_from_mag(mag, roll_a, pitch_a, declination_rad) : yaw;
        initialised = true;
        return;
    }
    // One sine and cosine of the current roll and pitch serve both the magnetometer's tilt
    // compensation and the Euler kinematics (a float sine costs 2000 cycles on the AVR).
    float sr = sinf(roll), cr = cosf(roll), sp = sinf(pitch), cp = cosf(pitch);
    float yaw_m = have_mag ? yaw_from_mag_sc(mag, cr, sr, cp, sp, declination_rad) : yaw;
    float p = gyro.x, q = gyro.y, r = gyro.z;
    if (cp < 1e-3f) cp = 1e-3f;
    float tp = sp / cp;
    float nroll = roll + dt_s * (p + (q * sr + r * cr) * tp);
    float npitch = pitch + dt_s * (q * cr - r * sr);
    float nyaw = yaw + dt_s * (q * sr + r * cr) / cp;
    float k = tau_s > 0 ? dt_s / tau_s : 1.0f;
    if (k > 1.0f) k = 1.0f;
    roll = wrap_pi(nroll + k * wrap_pi(roll_a - nroll));
    pitch = npitch + k * (pitch_a - npitch);
    yaw = have_mag ? wrap_pi(nyaw + k * wrap_pi(yaw_m - nyaw)) : wrap_pi(nyaw);
}

void DepthNav::update(uint32_t now_ms, float depth) {
    if (have && now_ms != t_ms) {
        float dt = (now_ms - t_ms) * 0.001f;
        float raw = (depth - depth_m) / dt;
        float a = dt / 0.3f;  // navigation.py's depth_rate_tau_s
        if (a > 1.0f) a = 1.0f;
        rate_m_s += a * (raw - rate_m_s);
    }
    depth_m = depth;
    t_ms = now_ms;
    have = true;
}

// ROV-LINK's fixed rule: rho 1000 kg/m^3, g 9.81 m/s^2, sea level 1013.25 hPa.
float depth_from_pressure_m(float press_hPa) { return (press_hPa - 1013.25f) * 100.0f / (1000.0f * 9.81f); }
