// Drivers for the reference board's sensors over hal::i2c (register map: INTERFACE.md):
// MPU-9250 (accel, gyro), its AK8963 magnetometer through the bypass, MS5837-30BA depth.
// Every transfer is bounded by the HAL's timeouts; a missing device is found at boot and
// never waited for again.
#pragma once
#include <stdint.h>
#include "ahrs.h"

static const float G0_M_S2 = 9.80665f;

// Sensor axes to body FRD (INTERFACE.md "Axes").
Vec3 mpu_to_body(int16_t x, int16_t y, int16_t z, float scale);
Vec3 ak_to_body(int16_t x, int16_t y, int16_t z, const float adj[3]);

class Mpu9250 {
public:
    bool present, healthy;
    uint8_t fails;
    Vec3 acc_m_s2, gyro_rad_s;  // body axes
    bool init();
    bool read();  // one 14-byte burst
};

class Ak8963 {
public:
    bool present, healthy;
    uint8_t fails;
    float adj[3];
    Vec3 mag_gauss;  // body axes
    bool init();
    bool read();  // true when a new sample was taken
};

class Ms5837 {
public:
    bool present, crc_ok, healthy;
    uint8_t fails;
    uint16_t C[8];
    uint8_t state;  // 0 idle, 1 converting D1, 2 converting D2
    uint32_t t_cmd_us;
    uint32_t d1;
    float press_hPa, temp_c;
    bool init();
    bool task(uint32_t now_us);  // true when a new pressure was computed
};

uint8_t ms5837_crc4(const uint16_t prom[8]);
// 30BA first and second order compensation: pressure in 0.1 mbar, temperature in 0.01 degC.
void ms5837_compute(const uint16_t C[8], uint32_t D1, uint32_t D2, int32_t *p_01mbar, int32_t *t_cdegc);
