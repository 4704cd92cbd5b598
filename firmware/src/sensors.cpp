#include "sensors.h"
#include "hal.h"

enum { MPU_ADDR = 0x68, AK_ADDR = 0x0C, MS_ADDR = 0x76, FAILS_UNHEALTHY = 3 };
static const float DEG2RAD = 0.017453292519943295f;

static bool wreg(uint8_t addr, uint8_t reg, uint8_t v) {
    uint8_t b[2] = {reg, v};
    return hal::i2c_write(addr, b, 2);
}

static void note(bool ok, uint8_t &fails, bool &healthy) {
    if (ok) {
        fails = 0;
        healthy = true;
    } else if (fails < 255 && ++fails >= FAILS_UNHEALTHY) {
        healthy = false;
    }
}

Vec3 mpu_to_body(int16_t x, int16_t y, int16_t z, float scale) {
    Vec3 v = {x * scale, -y * scale, -z * scale};
    return v;
}

Vec3 ak_to_body(int16_t x, int16_t y, int16_t z, const float adj[3]) {
    // 0.15 uT/LSB = 0.0015 gauss/LSB (16-bit output), then to body axes.
    float gx = x * adj[0] * 0.0015f, gy = y * adj[1] * 0.0015f, gz = z * adj[2] * 0.0015f;
    Vec3 v = {gy, -gx, gz};
    return v;
}

bool Mpu9250::init() {
    present = healthy = false;
    fails = 0;
    uint8_t who = 0;
    if (!hal::i2c_read_reg(MPU_ADDR, 0x75, &who, 1) || (who != 0x71 && who != 0x73)) return false;
    wreg(MPU_ADDR, 0x6B, 0x80);  // device reset
    hal::delay_ms(100);
    bool ok = wreg(MPU_ADDR, 0x6B, 0x01) && wreg(MPU_ADDR, 0x6C, 0x00) && wreg(MPU_ADDR, 0x1A, 0x04) &&
              wreg(MPU_ADDR, 0x19, 0x04) && wreg(MPU_ADDR, 0x1B, 0x08) && wreg(MPU_ADDR, 0x1C, 0x08) &&
              wreg(MPU_ADDR, 0x1D, 0x04) && wreg(MPU_ADDR, 0x6A, 0x00) && wreg(MPU_ADDR, 0x37, 0x02);
    present = ok;
    healthy = ok;
    return ok;
}

bool Mpu9250::read() {
    uint8_t b[14];
    bool ok = hal::i2c_read_reg(MPU_ADDR, 0x3B, b, 14);
    note(ok, fails, healthy);
    if (!ok) return false;
    int16_t ax = (int16_t)(b[0] << 8 | b[1]), ay = (int16_t)(b[2] << 8 | b[3]), az = (int16_t)(b[4] << 8 | b[5]);
    int16_t gx = (int16_t)(b[8] << 8 | b[9]), gy = (int16_t)(b[10] << 8 | b[11]), gz = (int16_t)(b[12] << 8 | b[13]);
    acc_m_s2 = mpu_to_body(ax, ay, az, G0_M_S2 / 8192.0f);  // +-4 g
    gyro_rad_s = mpu_to_body(gx, gy, gz, DEG2RAD / 65.5f);  // +-500 dps
    return true;
}

bool Ak8963::init() {
    present = healthy = false;
    fails = 0;
    uint8_t wia = 0;
    if (!hal::i2c_read_reg(AK_ADDR, 0x00, &wia, 1) || wia != 0x48) return false;
    uint8_t asa[3] = {128, 128, 128};
    bool ok = wreg(AK_ADDR, 0x0A, 0x00);
    hal::delay_ms(1);
    ok = ok && wreg(AK_ADDR, 0x0A, 0x0F);
    hal::delay_ms(1);
    ok = ok && hal::i2c_read_reg(AK_ADDR, 0x10, asa, 3);
    ok = ok && wreg(AK_ADDR, 0x0A, 0x00);
    hal::delay_ms(1);
    ok = ok && wreg(AK_ADDR, 0x0A, 0x16);  // 16-bit, continuous mode 2 (100 Hz)
    for (uint8_t i = 0; i < 3; i++) adj[i] = (asa[i] - 128) / 256.0f + 1.0f;
    present = healthy = ok;
    return ok;
}

bool Ak8963::read() {
    uint8_t st1 = 0;
    bool ok = hal::i2c_read_reg(AK_ADDR, 0x02, &st1, 1);
    if (ok && !(st1 & 0x01)) {
        note(true, fails, healthy);
        return false;  // no new sample yet
    }
    uint8_t b[7];
    ok = ok && hal::i2c_read_reg(AK_ADDR, 0x03, b, 7);
    note(ok, fails, healthy);
    if (!ok || (b[6] & 0x08)) return false;  // failed, or magnetic overflow (HOFL)
    mag_gauss = ak_to_body((int16_t)(b[1] << 8 | b[0]), (int16_t)(b[3] << 8 | b[2]), (int16_t)(b[5] << 8 | b[4]), adj);
    return true;
}

uint8_t ms5837_crc4(const uint16_t prom[8]) {
    uint16_t p[8];
    for (uint8_t i = 0; i < 8; i++) p[i] = prom[i];
    p[0] &= 0x0FFF;
    p[7] = 0;
    uint16_t rem = 0;
    for (uint8_t cnt = 0; cnt < 16; cnt++) {
        rem ^= (cnt & 1) ? (uint16_t)(p[cnt >> 1] & 0x00FF) : (uint16_t)(p[cnt >> 1] >> 8);
        for (uint8_t bit = 8; bit > 0; bit--) rem = (rem & 0x8000) ? (uint16_t)((rem << 1) ^ 0x3000) : (uint16_t)(rem << 1);
    }
    return (uint8_t)((rem >> 12) & 0x0F);
}

void ms5837_compute(const uint16_t C[8], uint32_t D1, uint32_t D2, int32_t *p_01mbar, int32_t *t_cdegc) {
    int32_t dT = (int32_t)D2 - (int32_t)((uint32_t)C[5] * 256u);
    int32_t TEMP = 2000 + (int32_t)(((int64_t)dT * C[6]) / 8388608LL);
    int64_t OFF = (int64_t)C[2] * 65536LL + ((int64_t)C[4] * dT) / 128;
    int64_t SENS = (int64_t)C[1] * 32768LL + ((int64_t)C[3] * dT) / 256;
    int32_t Ti;
    int64_t OFFi, SENSi;
    if (TEMP < 2000) {
        Ti = (int32_t)((3LL * dT * dT) / 8589934592LL);
        OFFi = (3LL * (TEMP - 2000) * (TEMP - 2000)) / 2;
        SENSi = (5LL * (TEMP - 2000) * (TEMP - 2000)) / 8;
        if (TEMP < -1500) {
            OFFi += 7LL * (TEMP + 1500) * (TEMP + 1500);
            SENSi += 4LL * (TEMP + 1500) * (TEMP + 1500);
        }
    } else {
        Ti = (int32_t)((2LL * dT * dT) / 137438953472LL);
        OFFi = ((int64_t)(TEMP - 2000) * (TEMP - 2000)) / 16;
        SENSi = 0;
    }
    OFF -= OFFi;
    SENS -= SENSi;
    *t_cdegc = TEMP - Ti;
    *p_01mbar = (int32_t)((((int64_t)D1 * SENS) / 2097152LL - OFF) / 8192LL);
}

static bool ms_cmd(uint8_t c) { return hal::i2c_write(MS_ADDR, &c, 1); }

static bool ms_adc(uint32_t *v) {
    uint8_t b[3];
    if (!ms_cmd(0x00) || !hal::i2c_read(MS_ADDR, b, 3)) return false;
    *v = (uint32_t)b[0] << 16 | (uint32_t)b[1] << 8 | b[2];
    return *v != 0;  // 0: the conversion was not finished (or never started)
}

bool Ms5837::init() {
    present = crc_ok = healthy = false;
    fails = 0;
    state = 0;
    if (!ms_cmd(0x1E)) return false;
    hal::delay_ms(3);
    bool ok = true;
    for (uint8_t i = 0; i < 7 && ok; i++) {
        uint8_t b[2];
        ok = hal::i2c_read_reg(MS_ADDR, (uint8_t)(0xA0 + 2 * i), b, 2);
        C[i] = (uint16_t)(b[0] << 8 | b[1]);
    }
    C[7] = 0;
    if (!ok) return false;
    present = true;
    crc_ok = ms5837_crc4(C) == (C[0] >> 12);
    healthy = crc_ok;
    return crc_ok;
}

bool Ms5837::task(uint32_t now_us) {
    if (!present || !crc_ok) return false;
    if (state != 0 && now_us - t_cmd_us < 10000u) return false;  // OSR 4096: 9.04 ms max
    bool ok = true;
    bool sample = false;
    if (state == 1) {
        ok = ms_adc(&d1);
        if (ok) {
            ok = ms_cmd(0x58);  // D2 (temperature), OSR 4096
            state = ok ? 2 : 0;
        } else {
            state = 0;
        }
    } else if (state == 2) {
        uint32_t d2;
        ok = ms_adc(&d2);
        if (ok) {
            int32_t p, t;
            ms5837_compute(C, d1, d2, &p, &t);
            press_hPa = p / 10.0f;  // 0.1 mbar units; 1 mbar = 1 hPa
            temp_c = t / 100.0f;
            sample = true;
        }
        state = 0;
    }
    if (state == 0) {
        bool started = ms_cmd(0x48);  // D1 (pressure), OSR 4096
        ok = ok && started;
        state = started ? 1 : 0;
    }
    t_cmd_us = now_us;
    note(ok, fails, healthy);
    return sample;
}
