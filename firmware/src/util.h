#pragma once
#include <stdint.h>
#include <math.h>

static inline float clampf(float v, float lo, float hi) { return v < lo ? lo : (v > hi ? hi : v); }
static inline bool is_finite(float v) { return !(isnan(v) || isinf(v)); }
static const float PI_F = 3.14159265358979f;
// Wrap to [-pi, pi), as firmware_sim's wrap_pi.
static inline float wrap_pi(float a) {
    float r = fmodf(a + PI_F, 2.0f * PI_F);
    if (r < 0) r += 2.0f * PI_F;
    return r - PI_F;
}
uint16_t crc16_ccitt(uint16_t crc, const uint8_t *data, uint16_t n);
