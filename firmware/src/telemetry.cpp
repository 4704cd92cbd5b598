#include "telemetry.h"

#include <math.h>

#include "app.h"
#include "commands.h"
#include "flight.h"
#include "hal.h"
#include "link.h"
#include "mav.h"
#include "nav.h"
#include "outbox.h"
#include "pgm.h"
#include "sources.h"
#include "text.h"
#include "util.h"

TelemetryCounters telemetry;

namespace {

// One periodic message of the plan: its id, name and default period in flash; the period
// a ground station set (SET_MESSAGE_INTERVAL) and the next due time beside it in RAM.
struct StreamDef {
    uint16_t msgid;
    uint16_t default_ms;
    char name[17];
};

// In the order they are looked at each pass (HEARTBEAT and SYS_STATUS go through the reply
// queue, so a full line never starves them).
const StreamDef PLAN[] PROGMEM = {
    {MAVLINK_MSG_ID_HEARTBEAT, 1000, "HEARTBEAT"},
    {MAVLINK_MSG_ID_SYS_STATUS, 1000, "SYS_STATUS"},
    {MAVLINK_MSG_ID_ATTITUDE, 20, "ATTITUDE"},
    {MAVLINK_MSG_ID_SCALED_IMU, 20, "SCALED_IMU"},
    {MAVLINK_MSG_ID_SCALED_PRESSURE2, 100, "SCALED_PRESSURE2"},
    {MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, 20, "SERVO_OUTPUT_RAW"},
    {MAVLINK_MSG_ID_VFR_HUD, 200, "VFR_HUD"},
    {MAVLINK_MSG_ID_ALTITUDE, 100, "ALTITUDE"},
};
const uint8_t N_PLAN = sizeof(PLAN) / sizeof(PLAN[0]);
const uint16_t MIN_PERIOD_MS = 20;  // 50 Hz, the sensors' sample rate: faster would only repeat samples

struct Stream {
    uint16_t period_ms;  // 0: not sent
    uint32_t next_ms;
};
Stream streams[N_PLAN];

int8_t stream_index(uint32_t msgid) {
    for (uint8_t i = 0; i < N_PLAN; i++)
        if (pgm_u16(&PLAN[i].msgid) == msgid) return (int8_t)i;
    return -1;
}

uint16_t win_due, win_skipped;
uint32_t win_end_ms;

int16_t i16(float v) {
    if (!(v > -32768.0f)) return -32768;  // also NaN
    if (v > 32767.0f) return 32767;
    return (int16_t)lroundf(v);
}

void send_attitude(uint32_t now) {
    const Ahrs &a = navigation.ahrs;
    mavlink_msg_attitude_send(MAVLINK_COMM_0, now, a.roll, a.pitch, a.yaw, a.rates.x, a.rates.y, a.rates.z);
}

void send_scaled_imu(uint32_t now) {
    const Readings &r = sensors.active().r;
    const float mg = 1000.0f / G0_M_S2;
    mavlink_msg_scaled_imu_send(MAVLINK_COMM_0, now, i16(r.acc_m_s2.x * mg), i16(r.acc_m_s2.y * mg),
                                i16(r.acc_m_s2.z * mg), i16(r.gyro_rad_s.x * 1000.0f), i16(r.gyro_rad_s.y * 1000.0f),
                                i16(r.gyro_rad_s.z * 1000.0f), i16(r.mag_gauss.x * 1000.0f),
                                i16(r.mag_gauss.y * 1000.0f), i16(r.mag_gauss.z * 1000.0f), 0);
}

void send_pressure(uint32_t now) {
    const Readings &r = sensors.active().r;
    mavlink_msg_scaled_pressure2_send(MAVLINK_COMM_0, now, r.pressure_hPa, 0.0f, i16(r.temp_c * 100.0f), 0);
}

void send_servo(uint32_t t_us) {
    const Contacts &c = flight.contacts;
    send_servo_values(t_us, c.servo_us(0), c.servo_us(1), c.servo_us(2));
}

// For a submarine every altitude is minus a depth: the surface is the local origin and the
// sea level; relative is to home; no terrain (NaN) and no altimeter (bottom clearance -1).
void send_altitude() {
    const DepthNav &d = navigation.depth;
    const Home &h = navigation.home;
    float up = -d.depth_m;
    mavlink_msg_altitude_send(MAVLINK_COMM_0, hal::micros(), up, up, up, (h.set ? h.z_m : 0.0f) + up, NAN, -1.0f);
}

void send_vfr_hud() {
    float deg = navigation.ahrs.yaw * (180.0f / PI_F);
    int16_t heading = (int16_t)lroundf(deg);
    heading = (int16_t)(((heading % 360) + 360) % 360);
    const DepthNav &d = navigation.depth;
    mavlink_msg_vfr_hud_send(MAVLINK_COMM_0, 0.0f, 0.0f, heading, 0, -d.depth_m, -d.rate_m_s);
}

uint16_t payload_len(uint16_t msgid) {
    switch (msgid) {
    case MAVLINK_MSG_ID_ATTITUDE: return MAVLINK_MSG_ID_ATTITUDE_LEN;
    case MAVLINK_MSG_ID_SCALED_IMU: return MAVLINK_MSG_ID_SCALED_IMU_LEN;
    case MAVLINK_MSG_ID_SCALED_PRESSURE2: return MAVLINK_MSG_ID_SCALED_PRESSURE2_LEN;
    case MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: return MAVLINK_MSG_ID_SERVO_OUTPUT_RAW_LEN;
    case MAVLINK_MSG_ID_VFR_HUD: return MAVLINK_MSG_ID_VFR_HUD_LEN;
    case MAVLINK_MSG_ID_ALTITUDE: return MAVLINK_MSG_ID_ALTITUDE_LEN;
    default: return MAVLINK_MSG_ID_SYS_STATUS_LEN;
    }
}

bool due(uint32_t &next, uint32_t period, uint32_t now) {
    if ((int32_t)(now - next) < 0) return false;
    next += period;
    if ((int32_t)(now - next) >= 0) next = now + period;  // skip missed slots instead of bursting
    return true;
}

// Whether a due message of the plan has something to say now.
bool has_data(uint16_t msgid, uint32_t now) {
    switch (msgid) {
    case MAVLINK_MSG_ID_ATTITUDE:
    case MAVLINK_MSG_ID_SCALED_IMU: return attitude_fresh(now);
    case MAVLINK_MSG_ID_SCALED_PRESSURE2:
    case MAVLINK_MSG_ID_ALTITUDE: return sensors.active().pressure_fresh(now);
    // A change report waiting in the queue stands for the periodic one (never after it).
    case MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: return !reply_pending(R_SERVO);
    default: return true;
    }
}

}  // namespace

void send_heartbeat() {
    uint8_t base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (vehicle.armed ? MAV_MODE_FLAG_SAFETY_ARMED : 0);
    uint8_t st = flight.fs.active() ? MAV_STATE_CRITICAL : (vehicle.armed ? MAV_STATE_ACTIVE : MAV_STATE_STANDBY);
    // ArduSub's identity: its mode numbers, and clients show their names (ROV-LINK.md).
    mavlink_msg_heartbeat_send(MAVLINK_COMM_0, MAV_TYPE_SUBMARINE, MAV_AUTOPILOT_ARDUPILOTMEGA, base, vehicle.mode, st);
}

// SYS_STATUS bits as rov_hil.firmware_sim.gcs.sensor_bits has them, with the bus's truth:
// present = what the active source has, the AHRS, relays, supply, pre-arm checks and the
// heading and depth laws; enabled = the sensors in use and the laws the mode runs (the
// relays while armed); healthy = all of it but sensors gone stale and a failing pre-arm
// check, and the geofence bit (no fence: none breached; MAVProxy reads an unhealthy fence
// bit as a breach).
void send_sys_status() {
    uint32_t now = hal::millis();
    const uint32_t MOTORS = MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS, BATTERY = MAV_SYS_STATUS_SENSOR_BATTERY,
                   AHRS = MAV_SYS_STATUS_AHRS, PREARM = MAV_SYS_STATUS_PREARM_CHECK, FENCE = MAV_SYS_STATUS_GEOFENCE;
    const uint32_t ATT = MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION, YAW = MAV_SYS_STATUS_SENSOR_YAW_POSITION,
                   Z = MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL;
    const SensorSource &src = sensors.active();
    uint32_t present_sensors = src.present_bits();
    uint32_t fresh_bits = src.healthy_bits(now);
    uint8_t mode = vehicle.mode;
    bool armed = vehicle.armed;
    uint32_t present = present_sensors | AHRS | MOTORS | BATTERY | PREARM | ATT | YAW | Z;
    uint32_t enabled = present_sensors | AHRS | BATTERY | PREARM | (armed ? MOTORS : 0u);
    if (mode == MODE_STABILIZE || mode == MODE_ALT_HOLD || mode == MODE_SURFACE) enabled |= ATT | YAW;
    if (mode == MODE_ALT_HOLD || mode == MODE_SURFACE) enabled |= Z;
    uint32_t health = (present | FENCE) & ~(present_sensors & ~fresh_bits);
    if (!attitude_fresh(now)) health &= ~AHRS;
    const Battery &batt = sensors.battery;
    if (!batt.have) health &= ~BATTERY;
    if (!armed && !prearm(now, false)) health &= ~PREARM;  // "always healthy when armed" (MAVLink)
    const LinkCounters &lc = link_counters;
    uint32_t errors = lc.crc_errors + lc.unknown_ids + lc.sign_rejects + lc.truncated + hal::uart_rx_overruns();
    uint16_t mv = batt.have ? (uint16_t)clampf(batt.V * 1000.0f, 0, 65534) : 0;
    float busy = 100.0f - app_scheduler().stats.last_idle_pct;
    mavlink_msg_sys_status_send(MAVLINK_COMM_0, present, enabled, health, (uint16_t)(busy * 10.0f), mv, -1, -1,
                                telemetry.drop_rate_comm, (uint16_t)(errors > 65535 ? 65535 : errors),
                                sensors.hil_active() ? 1 : 0, 0, 0, 0, 0, 0, 0);
}

void send_home() {
    const float q[4] = {1.0f, 0.0f, 0.0f, 0.0f};
    const Home &h = navigation.home;
    mavlink_msg_home_position_send(MAVLINK_COMM_0, 0, 0, 0, 0.0f, 0.0f, h.set ? h.z_m : 0.0f, q, 0.0f, 0.0f, 0.0f,
                                   h.t_us);
}

void send_autopilot_version() {
    uint8_t custom[8] = {0};
    uint8_t uid2[18] = {0};
    // Integer parameters C-cast into the float (PARAM_FLOAT is that encoding's old name);
    // missions kept (MISSION_INT); COMMAND_INT taken as COMMAND_LONG is.
    uint64_t caps = MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST |
                    MAV_PROTOCOL_CAPABILITY_MISSION_INT | MAV_PROTOCOL_CAPABILITY_COMMAND_INT |
                    MAV_PROTOCOL_CAPABILITY_MAVLINK2;
    // flight_sw_version: major.minor.patch.type (FIRMWARE_VERSION_TYPE_OFFICIAL = 255)
    mavlink_msg_autopilot_version_send(MAVLINK_COMM_0, caps, 0x010000FFu, 0, 0, 2560, custom, custom, custom, 0, 0,
                                       0, uid2);
}

void send_servo_values(uint32_t t_us, uint16_t a, uint16_t b, uint16_t c) {
    mavlink_msg_servo_output_raw_send(MAVLINK_COMM_0, t_us, 0, a, b, c, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0);
}

uint8_t pack_servo() {
    uint8_t v = 0;
    for (uint8_t i = 0; i < 3; i++) {
        uint16_t us = flight.contacts.servo_us(i);
        v |= (uint8_t)((us == 1900 ? 1 : us == 1100 ? 2 : 0) << (2 * i));
    }
    return v;
}

uint16_t unpack_servo(uint8_t v, uint8_t i) {
    uint8_t k = (v >> (2 * i)) & 3;
    return k == 1 ? 1900 : k == 2 ? 1100 : 1500;
}

bool is_plan_message(uint32_t id) { return stream_index(id) >= 0; }

int32_t message_interval_us(uint32_t msgid) {
    int8_t i = stream_index(msgid);
    if (i < 0) return 0;
    return streams[i].period_ms ? (int32_t)streams[i].period_ms * 1000 : -1;
}

uint8_t set_message_interval(float id_param, float interval_us) {
    bool whole = is_finite(id_param) && id_param >= 0 && id_param < 1000000.0f && id_param == floorf(id_param);
    int8_t i = whole ? stream_index((uint32_t)id_param) : -1;
    char w[20];
    if (i < 0) {
        if (whole) text_format(w, sizeof(w), FSTR("%lu"), (unsigned long)id_param);
        else float_words(id_param, w, sizeof(w));
        say(MAV_SEVERITY_NOTICE, FSTR("Message %s not available"), w);
        return MAV_RESULT_UNSUPPORTED;
    }
    char name[17];
    pgm_memcpy(name, PLAN[i].name, sizeof(name));
    if (pgm_u16(&PLAN[i].msgid) == MAVLINK_MSG_ID_HEARTBEAT) {
        // The failsafes and every ground station's link supervision count on it.
        say(MAV_SEVERITY_WARNING, FSTR("%s stays at 1 Hz"), name);
        return MAV_RESULT_DENIED;
    }
    uint16_t period;
    if (interval_us == -1.0f) {
        period = 0;
    } else if (interval_us == 0.0f) {
        period = pgm_u16(&PLAN[i].default_ms);
    } else if (is_finite(interval_us) && interval_us > 0 && interval_us <= 65535000.0f) {
        if (interval_us < MIN_PERIOD_MS * 1000.0f) {
            say(MAV_SEVERITY_WARNING, FSTR("%s at most %u Hz"), name, (unsigned)(1000 / MIN_PERIOD_MS));
            return MAV_RESULT_DENIED;
        }
        period = (uint16_t)lroundf(interval_us / 1000.0f);
    } else {
        text_format(w, sizeof(w), FSTR("%g"), (double)interval_us);
        say(MAV_SEVERITY_WARNING, FSTR("Interval %s us not valid"), w);
        return MAV_RESULT_DENIED;
    }
    streams[i].period_ms = period;
    streams[i].next_ms = hal::millis();
    return MAV_RESULT_ACCEPTED;
}

void send_plan_message(uint16_t msgid, uint32_t now) {
    switch (msgid) {
    case MAVLINK_MSG_ID_HEARTBEAT: send_heartbeat(); break;
    case MAVLINK_MSG_ID_SYS_STATUS: send_sys_status(); break;
    case MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: send_servo(hal::micros()); break;
    case MAVLINK_MSG_ID_VFR_HUD: send_vfr_hud(); break;
    case MAVLINK_MSG_ID_ATTITUDE: if (attitude_fresh(now)) send_attitude(now); break;
    case MAVLINK_MSG_ID_SCALED_IMU: if (attitude_fresh(now)) send_scaled_imu(now); break;
    case MAVLINK_MSG_ID_SCALED_PRESSURE2: if (sensors.active().pressure_fresh(now)) send_pressure(now); break;
    case MAVLINK_MSG_ID_ALTITUDE: if (sensors.active().pressure_fresh(now)) send_altitude(); break;
    default: break;
    }
}

void telemetry_start(uint32_t now) {
    for (uint8_t i = 0; i < N_PLAN; i++) {
        streams[i].period_ms = pgm_u16(&PLAN[i].default_ms);
        streams[i].next_ms = now;
    }
    win_end_ms = now + 1000;
}

bool task_telemetry(uint32_t now_us) {
    uint32_t now = hal::millis();
    for (uint8_t i = 0; i < N_PLAN; i++) {
        Stream &s = streams[i];
        uint16_t msgid = pgm_u16(&PLAN[i].msgid);
        if (!s.period_ms || !due(s.next_ms, s.period_ms, now) || !has_data(msgid, now)) continue;
        if (msgid == MAVLINK_MSG_ID_HEARTBEAT) {
            push_reply(R_HEARTBEAT);
        } else if (msgid == MAVLINK_MSG_ID_SYS_STATUS) {
            push_reply(R_SYS_STATUS);
        } else {
            win_due++;
            if (room(payload_len(msgid), true)) {
                send_plan_message(msgid, now);
            } else {
                win_skipped++;
                telemetry.tx_skipped++;
            }
        }
    }
    if ((int32_t)(now - win_end_ms) >= 0) {
        telemetry.drop_rate_comm = win_due ? (uint16_t)((10000ul * win_skipped) / win_due) : 0;
        win_due = win_skipped = 0;
        win_end_ms = now + 1000;
    }
    return true;
}
