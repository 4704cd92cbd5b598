// Attitude from raw IMU samples: the complementary filter of rov_hil/firmware_sim/ahrs.py (gyro
// rates through the Euler kinematics, pulled towards roll/pitch from gravity and yaw from
// the tilt-compensated magnetometer with time constant tau_s), in float32.
#pragma once
#include <stdint.h>

struct Vec3 { float x, y, z; };

float tilt_roll(const Vec3 &f);
float tilt_pitch(const Vec3 &f);
float yaw_from_mag(const Vec3 &m, float roll, float pitch, float declination_rad);

class Ahrs {
public:
    float roll, pitch, yaw;
    Vec3 rates;
    bool initialised;
    float tau_s;
    float declination_rad;

    void reset();
    // have_mag false: yaw is the integrated gyro only (no magnetometer on the bus).
    void update(float dt_s, const Vec3 &acc, const Vec3 &gyro, const Vec3 &mag, bool have_mag);
};

// rov_hil/control/navigation.py's depth and its filtered rate (no velocity sensor).
class DepthNav {
public:
    bool have;
    float depth_m, rate_m_s;
    uint32_t t_ms;
    void reset() { have = false; depth_m = rate_m_s = 0.0f; t_ms = 0; }
    void update(uint32_t now_ms, float depth);
};

float depth_from_pressure_m(float press_hPa);
