#include "sources.h"

#include "hal.h"
#include "nav.h"
#include "outbox.h"
#include "params.h"
#include "pgm.h"
#include "util.h"

Sensors sensors;

namespace {

enum { STALE_MS = 500 };  // a sample older than this is not fresh

const uint32_t GYRO_ACCEL = MAV_SYS_STATUS_SENSOR_3D_GYRO | MAV_SYS_STATUS_SENSOR_3D_ACCEL;
const uint32_t MAG = MAV_SYS_STATUS_SENSOR_3D_MAG, PRESSURE = MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE;

bool fresh(bool have, uint32_t t_ms, uint32_t now_ms) { return have && now_ms - t_ms <= STALE_MS; }

float sample_dt_s(bool have, uint32_t last_ms, uint32_t now_ms) {
    return have ? clampf((now_ms - last_ms) * 0.001f, 0.0f, 0.1f) : 0.0f;
}

bool refuse(bool report, const char *text_P) {
    if (report) say(MAV_SEVERITY_CRITICAL, text_P);
    return false;
}

}  // namespace

bool SensorSource::imu_fresh(uint32_t now) const { return fresh(r.have_imu, r.imu_ms, now); }
bool SensorSource::pressure_fresh(uint32_t now) const { return fresh(r.have_pressure, r.pressure_ms, now); }

bool attitude_fresh(uint32_t now) { return navigation.ahrs.initialised && sensors.active().imu_fresh(now); }

// --- the bus ----------------------------------------------------------------------------

void BusSensors::init() {
    mpu.init();
    if (mpu.present) ak.init();  // the AK8963 is reachable only through the MPU's bypass
    ms.init();
}

bool BusSensors::missing() const { return !mpu.present || !ms.present || !ms.crc_ok; }

void BusSensors::say_found() const {
    if (mpu.present) say(MAV_SEVERITY_INFO, FSTR("IMU MPU-9250 found"));
    if (ak.present) say(MAV_SEVERITY_INFO, FSTR("Magnetometer AK8963 found"));
    if (ms.present && ms.crc_ok) say(MAV_SEVERITY_INFO, FSTR("Depth sensor MS5837-30BA found"));
}

void BusSensors::say_missing() const {
    if (!mpu.present) say(MAV_SEVERITY_CRITICAL, FSTR("IMU missing: no MPU-9250 at 0x68"));
    if (!ak.present) say(MAV_SEVERITY_CRITICAL, FSTR("Magnetometer missing: no AK8963 at 0x0C"));
    if (!ms.present) say(MAV_SEVERITY_CRITICAL, FSTR("Depth sensor missing: no MS5837 at 0x76"));
    else if (!ms.crc_ok) say(MAV_SEVERITY_CRITICAL, FSTR("Depth sensor PROM CRC bad"));
}

// A device that is still absent NACKs its address at once; one that appears is set up
// once, with the MPU-9250's 100 ms reset wait.
void BusSensors::reprobe() {
    if (!mpu.present && mpu.init()) {
        say(MAV_SEVERITY_INFO, FSTR("IMU MPU-9250 found"));
        r.have_imu = false;
    }
    if (mpu.present && !ak.present && ak.init()) {
        say(MAV_SEVERITY_INFO, FSTR("Magnetometer AK8963 found"));
        r.have_mag = false;
        r.mag_gauss = Vec3{0.0f, 0.0f, 0.0f};
    }
    if ((!ms.present || !ms.crc_ok) && ms.init()) {
        say(MAV_SEVERITY_INFO, FSTR("Depth sensor MS5837-30BA found"));
        r.have_pressure = false;
    }
}

uint32_t BusSensors::present_bits() const {
    uint32_t bits = 0;
    if (mpu.present) bits |= GYRO_ACCEL;
    if (ak.present) bits |= MAG;
    if (ms.present && ms.crc_ok) bits |= PRESSURE;
    return bits;
}

uint32_t BusSensors::healthy_bits(uint32_t now) const {
    uint32_t bits = 0;
    if (mpu.healthy && imu_fresh(now)) bits |= GYRO_ACCEL;
    if (ak.healthy && fresh(r.have_mag, r.mag_ms, now)) bits |= MAG;
    if (ms.healthy && pressure_fresh(now)) bits |= PRESSURE;
    return bits;
}

bool BusSensors::prearm(uint32_t now, bool report) const {
    if (!mpu.present) return refuse(report, FSTR("Arm refused: IMU missing (MPU-9250)"));
    if (!mpu.healthy || !imu_fresh(now)) return refuse(report, FSTR("Arm refused: IMU not healthy"));
    if (!ms.present || !ms.crc_ok) return refuse(report, FSTR("Arm refused: depth sensor missing (MS5837)"));
    if (!ms.healthy || !pressure_fresh(now)) return refuse(report, FSTR("Arm refused: depth sensor not healthy"));
    return true;
}

bool task_imu(uint32_t now_us) {
    BusSensors &b = sensors.bus;
    if (sensors.hil_active() || !b.mpu.present) return false;
    if (!b.mpu.read()) return true;
    uint32_t now = hal::millis();
    float dt = sample_dt_s(b.r.have_imu, b.r.imu_ms, now);
    b.r.acc_m_s2 = b.mpu.acc_m_s2;
    b.r.gyro_rad_s = b.mpu.gyro_rad_s;
    // The compass offsets calibrate this chip; COMPASS_OFS_* are in milligauss.
    Vec3 mag = b.r.mag_gauss;
    mag.x -= g_param[P_COMPASS_OFS_X] * 0.001f;
    mag.y -= g_param[P_COMPASS_OFS_Y] * 0.001f;
    mag.z -= g_param[P_COMPASS_OFS_Z] * 0.001f;
    nav_attitude_sample(dt, b.r.acc_m_s2, b.r.gyro_rad_s, mag, fresh(b.r.have_mag, b.r.mag_ms, now));
    b.r.imu_ms = now;
    b.r.have_imu = true;
    return true;
}

bool task_mag(uint32_t now_us) {
    BusSensors &b = sensors.bus;
    if (sensors.hil_active() || !b.ak.present) return false;
    if (b.ak.read()) {
        b.r.mag_gauss = b.ak.mag_gauss;
        b.r.mag_ms = hal::millis();
        b.r.have_mag = true;
    }
    return true;
}

bool task_baro(uint32_t now_us) {
    BusSensors &b = sensors.bus;
    if (sensors.hil_active() || !b.ms.present || !b.ms.crc_ok) return false;
    if (b.ms.state != 0 && now_us - b.ms.t_cmd_us < 10000u) return false;
    if (b.ms.task(now_us)) {
        uint32_t now = hal::millis();
        b.r.pressure_hPa = b.ms.press_hPa;
        b.r.temp_c = b.ms.temp_c;
        b.r.pressure_ms = now;
        b.r.have_pressure = true;
        nav_pressure_sample(now, b.r.pressure_hPa);
    }
    return true;
}

// --- hardware in the loop -----------------------------------------------------------------

uint32_t HilSensors::present_bits() const { return GYRO_ACCEL | MAG | PRESSURE; }

uint32_t HilSensors::healthy_bits(uint32_t now) const { return imu_fresh(now) ? present_bits() : 0; }

bool HilSensors::prearm(uint32_t now, bool report) const {
    if (!imu_fresh(now)) return refuse(report, FSTR("Arm refused: no HIL_SENSOR (HIL bridge running?)"));
    return true;
}

void hil_sensor_msg(const mavlink_hil_sensor_t &h, uint32_t now) {
    float v[10] = {h.xacc, h.yacc, h.zacc, h.xgyro, h.ygyro, h.zgyro, h.xmag, h.ymag, h.zmag, h.abs_pressure};
    for (uint8_t i = 0; i < 10; i++)
        if (!is_finite(v[i])) return;
    HilSensors &s = sensors.hil;
    float dt = sample_dt_s(s.r.have_imu, s.r.imu_ms, now);
    s.r.acc_m_s2 = Vec3{h.xacc, h.yacc, h.zacc};
    s.r.gyro_rad_s = Vec3{h.xgyro, h.ygyro, h.zgyro};
    s.r.mag_gauss = Vec3{h.xmag, h.ymag, h.zmag};
    s.r.pressure_hPa = h.abs_pressure;
    s.r.temp_c = is_finite(h.temperature) ? h.temperature : 20.0f;
    nav_attitude_sample(dt, s.r.acc_m_s2, s.r.gyro_rad_s, s.r.mag_gauss, true);
    nav_pressure_sample(now, s.r.pressure_hPa);
    s.r.imu_ms = s.r.mag_ms = s.r.pressure_ms = now;
    s.r.have_imu = s.r.have_mag = s.r.have_pressure = true;
    if (!s.active) {
        s.active = true;
        say(MAV_SEVERITY_NOTICE, FSTR("HIL: sensors from HIL_SENSOR"));
    }
}

void hil_check_lost(uint32_t now) {
    if (!sensors.hil.active || sensors.hil.imu_fresh(now)) return;
    sensors.hil.active = false;
    const BusSensors &b = sensors.bus;
    if (b.mpu.present || (b.ms.present && b.ms.crc_ok)) say(MAV_SEVERITY_NOTICE, FSTR("HIL_SENSOR lost: bus sensors"));
    else say(MAV_SEVERITY_NOTICE, FSTR("HIL_SENSOR lost: no sensors"));
}

// --- the supply -------------------------------------------------------------------------

bool task_adc(uint32_t now_us) {
    Battery &b = sensors.battery;
    if (b.adc_busy) {
        if (!hal::adc_ready()) return false;
        float v = hal::adc_value() / 1024.0f * g_param[P_BATT_VREF_V] * g_param[P_BATT_DIV_RATIO];
        b.V = b.have ? b.V + 0.1f * (v - b.V) : v;  // 1 s low-pass at 10 Hz samples
        b.have = true;
        b.adc_busy = false;
        return true;
    }
    hal::adc_start(0);
    b.adc_busy = true;
    return true;
}
