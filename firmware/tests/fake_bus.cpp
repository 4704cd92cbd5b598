// Register-level models of the reference board's sensors for the host tests (the simboard
// does the same inside simavr): MPU-9250 with its AK8963 behind the bypass, MS5837-30BA.
#include "host.h"
#include "sensors.h"
#include <math.h>
#include <string.h>

namespace host {
bool mpu_on, ms_on;
float roll, pitch, yaw;
float rates[3];
float press_mbar_unused;
uint32_t ms_d1, ms_d2;
uint16_t ms_prom[8];

static uint8_t mpu_regs[128];
static uint8_t mpu_ptr;
static bool bypass;
static uint8_t ak_regs[32];
static uint8_t ak_ptr;
static uint8_t ms_last_cmd, ms_pending;  // pending: 0 none, 1 D1, 2 D2
static uint64_t ms_conv_start;
static uint32_t ms_adc;
static bool ms_adc_armed;

static const float EARTH[3] = {0.18f, 0.05f, -0.55f};  // gauss, NED (hil.vehicle_report)

static void ned_to_body(const float v[3], float b[3]) {
    float cr = cosf(roll), sr = sinf(roll), cp = cosf(pitch), sp = sinf(pitch), cy = cosf(yaw), sy = sinf(yaw);
    float x1 = cy * v[0] + sy * v[1], y1 = -sy * v[0] + cy * v[1];
    float x2 = cp * x1 - sp * v[2], z2 = sp * x1 + cp * v[2];
    b[0] = x2;
    b[1] = cr * y1 + sr * z2;
    b[2] = -sr * y1 + cr * z2;
}

static void put16be(uint8_t *p, float v) {
    long i = lroundf(v);
    if (i > 32767) i = 32767;
    if (i < -32768) i = -32768;
    p[0] = (uint8_t)((uint16_t)i >> 8);
    p[1] = (uint8_t)i;
}
static void put16le(uint8_t *p, float v) {
    long i = lroundf(v);
    p[0] = (uint8_t)i;
    p[1] = (uint8_t)((uint16_t)i >> 8);
}

static void mpu_sample() {
    float g[3] = {0, 0, -G0_M_S2};  // specific force at rest: minus gravity (NED z down)
    float f[3];
    ned_to_body(g, f);
    // body -> MPU axes (x, -y, -z); +-4 g = 8192 LSB/g, +-500 dps = 65.5 LSB/(deg/s)
    float s = 8192.0f / G0_M_S2;
    put16be(&mpu_regs[0x3B], f[0] * s);
    put16be(&mpu_regs[0x3D], -f[1] * s);
    put16be(&mpu_regs[0x3F], -f[2] * s);
    float gs = 65.5f * 57.29578f;
    put16be(&mpu_regs[0x43], rates[0] * gs);
    put16be(&mpu_regs[0x45], -rates[1] * gs);
    put16be(&mpu_regs[0x47], -rates[2] * gs);
}

static void ak_sample() {
    float b[3];
    ned_to_body(EARTH, b);
    // body -> AK axes (-by, bx, bz), 0.0015 gauss/LSB with ASA = 128 (no adjustment)
    put16le(&ak_regs[0x03], -b[1] / 0.0015f);
    put16le(&ak_regs[0x05], b[0] / 0.0015f);
    put16le(&ak_regs[0x07], b[2] / 0.0015f);
    ak_regs[0x02] = 0x01;  // DRDY
    ak_regs[0x09] = 0x00;
}

void bus_reset() {
    mpu_on = ms_on = false;
    roll = pitch = yaw = 0;
    rates[0] = rates[1] = rates[2] = 0;
    memset(mpu_regs, 0, sizeof(mpu_regs));
    mpu_regs[0x75] = 0x71;
    memset(ak_regs, 0, sizeof(ak_regs));
    ak_regs[0x00] = 0x48;
    ak_regs[0x10] = ak_regs[0x11] = ak_regs[0x12] = 128;
    bypass = false;
    // The 30BA datasheet's example: 3999.8 mbar, 19.8 degC.
    uint16_t prom[8] = {0, 34982, 36352, 20328, 22354, 26646, 26146, 0};
    prom[0] = (uint16_t)(ms5837_crc4(prom) << 12);
    memcpy(ms_prom, prom, sizeof(prom));
    ms_d1 = 4958179;
    ms_d2 = 6815414;
    ms_pending = 0;
    ms_adc_armed = false;
}

bool bus_write(uint8_t addr, const uint8_t *d, uint8_t n) {
    if (addr == 0x68 && mpu_on) {
        mpu_ptr = d[0] & 0x7F;
        if (n >= 2) {
            mpu_regs[mpu_ptr] = d[1];
            if (mpu_ptr == 0x37) bypass = (d[1] & 0x02) != 0;
            if (mpu_ptr == 0x6B && (d[1] & 0x80)) bypass = false;
        }
        return true;
    }
    if (addr == 0x0C && mpu_on && bypass) {
        ak_ptr = d[0] & 0x1F;
        if (n >= 2) ak_regs[ak_ptr] = d[1];
        return true;
    }
    if (addr == 0x76 && ms_on) {
        uint8_t c = d[0];
        ms_last_cmd = c;
        if (c == 0x48 || c == 0x58) {
            ms_pending = c == 0x48 ? 1 : 2;
            ms_conv_start = t_ticks;
        } else if (c == 0x00) {
            bool done = ms_pending && t_ticks - ms_conv_start >= 2 * 9040;
            ms_adc = done ? (ms_pending == 1 ? ms_d1 : ms_d2) : 0;
            ms_pending = 0;
            ms_adc_armed = true;
        }
        return true;
    }
    return false;  // no ACK: nobody at this address
}

bool bus_read(uint8_t addr, uint8_t *out, uint8_t n) {
    if (addr == 0x68 && mpu_on) {
        mpu_sample();
        for (uint8_t i = 0; i < n; i++) out[i] = mpu_regs[(mpu_ptr + i) & 0x7F];
        return true;
    }
    if (addr == 0x0C && mpu_on && bypass) {
        if (ak_ptr == 0x02) ak_sample();
        for (uint8_t i = 0; i < n; i++) out[i] = ak_regs[(ak_ptr + i) & 0x1F];
        return true;
    }
    if (addr == 0x76 && ms_on) {
        if (ms_last_cmd >= 0xA0 && ms_last_cmd <= 0xAE) {
            uint16_t w = ms_prom[(ms_last_cmd - 0xA0) / 2];
            out[0] = (uint8_t)(w >> 8);
            if (n > 1) out[1] = (uint8_t)w;
        } else if (ms_adc_armed && n == 3) {
            out[0] = (uint8_t)(ms_adc >> 16);
            out[1] = (uint8_t)(ms_adc >> 8);
            out[2] = (uint8_t)ms_adc;
            ms_adc_armed = false;
        } else {
            memset(out, 0, n);
        }
        return true;
    }
    return false;
}
}  // namespace host
