// Where the board's measurements come from. Two sources deliver the same readings through
// one interface (SensorSource): the sensors on the I2C bus (MPU-9250, its AK8963, the
// MS5837), and in hardware-in-the-loop the HIL_SENSOR stream of the PC's model. The first
// valid HIL_SENSOR makes HIL the active source; half a second without one hands back to the
// bus. The rest of the firmware reads sensors.active() and never asks which one it is, but
// for what it reports (SYS_STATUS errors_count1, the LED).
#pragma once
#include <stdint.h>

#include "ahrs.h"
#include "mav.h"
#include "sensors.h"

// What a source last delivered, on the millisecond clock.
struct Readings {
    Vec3 acc_m_s2, gyro_rad_s, mag_gauss;  // body axes; the magnetometer zero until its first sample
    float pressure_hPa, temp_c;
    uint32_t imu_ms, mag_ms, pressure_ms;
    bool have_imu, have_mag, have_pressure;
};

class SensorSource {
public:
    Readings r;
    bool imu_fresh(uint32_t now_ms) const;
    bool pressure_fresh(uint32_t now_ms) const;
    // SYS_STATUS sensor bits (gyro, accelerometer, magnetometer, pressure) the source has,
    // and of those the ones delivering now.
    virtual uint32_t present_bits() const = 0;
    virtual uint32_t healthy_bits(uint32_t now_ms) const = 0;
    // Ready to fly on this source; with report, the first reason not to in a STATUSTEXT.
    virtual bool prearm(uint32_t now_ms, bool report) const = 0;
};

class BusSensors : public SensorSource {
public:
    Mpu9250 mpu;
    Ak8963 ak;
    Ms5837 ms;
    void init();  // each probe bounded: a missing device NACKs, a stuck bus times out
    bool missing() const;  // the IMU or the depth sensor (the LED, the repeated texts)
    void say_found() const;
    void say_missing() const;
    void reprobe();  // a cable fixed while disarmed: look again for what was missing
    uint32_t present_bits() const;
    uint32_t healthy_bits(uint32_t now_ms) const;
    bool prearm(uint32_t now_ms, bool report) const;
};

class HilSensors : public SensorSource {
public:
    bool active;
    uint32_t present_bits() const;
    uint32_t healthy_bits(uint32_t now_ms) const;
    bool prearm(uint32_t now_ms, bool report) const;
};

// The supply voltage on A0 through the divider (BATT_DIV_RATIO, BATT_VREF_V).
struct Battery {
    float V;
    bool have, adc_busy;
};

struct Sensors {
    BusSensors bus;
    HilSensors hil;
    Battery battery;
    SensorSource &active() { return hil.active ? (SensorSource &)hil : (SensorSource &)bus; }
    bool hil_active() const { return hil.active; }
};
extern Sensors sensors;

// The filter has started and its source delivers.
bool attitude_fresh(uint32_t now_ms);

void hil_sensor_msg(const mavlink_hil_sensor_t &h, uint32_t now_ms);
void hil_check_lost(uint32_t now_ms);  // housekeeping: HIL_SENSOR stale hands back to the bus

bool task_imu(uint32_t now_us);
bool task_mag(uint32_t now_us);
bool task_baro(uint32_t now_us);
bool task_adc(uint32_t now_us);
