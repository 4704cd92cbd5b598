// The board's application: boot, the tasks, and what it does with each message.
// Everything the link can bring is validated here; nothing it brings can block, allocate
// or reach the relays except through the relay logic and the contact sequencer.
#include "app.h"

#include <math.h>
#include <stddef.h>

#include "ahrs.h"
#include "control.h"
#include "failsafe.h"
#include "hal.h"
#include "mav.h"
#include "params.h"
#include "pgm.h"
#include "relays.h"
#include "scheduler.h"
#include "sensors.h"
#include "storage.h"
#include "text.h"
#include "util.h"

mavlink_system_t mavlink_system = {1, 1};

// The generated send functions end here: the frame goes into the TX ring (callers
// checked its room first, so nothing waits).
void mav_send_bytes(mavlink_channel_t chan, const uint8_t *buf, uint16_t len) { hal::uart_write(buf, len); }

namespace {

enum {
    VEHICLE_SYSTEM = 1, VEHICLE_COMPONENT = 1,
    STALE_MS = 500,              // a sensor or HIL_SENSOR older than this is not fresh
    COUNTER_SAVE_MS = 60000,     // relay counters at most once a minute while they change
    LOOP_TEXT_MS = 30000,
    SENSOR_TEXT_MS = 10000,
    N_REPLIES = 16, N_TEXTS = 8, N_UNSUPPORTED = 8, N_REJECT_KINDS = 4,
    FRAME_OVERHEAD = MAVLINK_NUM_NON_PAYLOAD_BYTES,  // unsigned MAVLink 2 frame = payload + 12
};

// --- state ---------------------------------------------------------------------------
Mpu9250 mpu;
Ak8963 ak;
Ms5837 ms;
Ahrs ahrs;
DepthNav dnav;
Autopilot autopilot;
Failsafes fs;
RelayBank bank;
Contacts contacts;
Scheduler sched;

bool armed;
uint8_t mode = MODE_MANUAL;
Pilot pilot = {0, 0, 500, 0};
bool lights_req;
uint32_t servo_time_us;
uint8_t reset_cause;

uint32_t imu_ms, mag_ms, baro_ms;
bool imu_have, mag_have, baro_have;
float baro_hPa, baro_temp_c;

bool hil_active, hil_have;
uint32_t hil_ms;
Vec3 hil_acc, hil_gyro, hil_mag;
float hil_hPa, hil_temp_c;

float batt_V;
bool batt_have, adc_busy;

// Home: where the vehicle started, local NED (x = y = 0, z = the depth of the first fix).
bool home_set;
float home_z_m;
uint32_t home_t_us;

void note_home(float depth_m) {
    if (home_set) return;
    home_set = true;
    home_z_m = depth_m;
    home_t_us = hal::micros();
}

uint32_t rx_frames, crc_errors, unknown_ids, sign_rejects, tx_skipped, replies_dropped, truncated;
uint16_t win_due, win_skipped, drop_rate_comm;
uint32_t win_end_ms;

mavlink_message_t rxmsg;
mavlink_status_t rxstatus;

enum ReplyKind : uint8_t {
    R_TEXT, R_ACK, R_PARAM, R_HEARTBEAT, R_SYS_STATUS, R_SERVO, R_AUTOPILOT_VERSION, R_MSG, R_HOME,
    R_MISSION_COUNT, R_MISSION_ACK,
};
struct Reply { uint8_t kind, b; uint16_t a; uint32_t t; };
Reply replies[N_REPLIES];
uint8_t r_head, r_count;
struct Text { uint8_t sev; char s[MAVLINK_MSG_STATUSTEXT_FIELD_TEXT_LEN + 1]; };
Text texts[N_TEXTS];
uint8_t t_head, t_count;

uint32_t next_att_ms, next_imu_ms, next_press_ms, next_servo_ms, next_hb_ms, next_sys_ms, next_vfr_ms;
int16_t param_stream = -1;
uint16_t unsupported[N_UNSUPPORTED];
uint8_t n_unsupported;

// Signing: the key and timestamp as stored in EEPROM (0x200).
struct __attribute__((packed)) SignImage { uint8_t magic[2]; uint8_t key[32]; uint64_t timestamp; uint16_t crc; };
SignImage simg;
mavlink_signing_t signing;
mavlink_signing_streams_t streams;
bool signing_on;
struct Reject { uint8_t kind; uint16_t n; uint32_t msgid; };
Reject rejects[N_REJECT_KINDS];
uint8_t n_rejects;
uint32_t next_reject_note_ms;
enum { REJ_UNSIGNED, REJ_BAD, REJ_REPLAY };

// Relay counters: 8 rotating EEPROM slots of 32 bytes.
struct CounterSlot { uint32_t seq; uint32_t ops[N_RELAY_PINS]; uint16_t crc; uint16_t spare; };
CounterSlot cslot;
uint32_t saved_ops[N_RELAY_PINS];
uint8_t cslot_index;
uint32_t last_counter_save_ms, counter_saves;
bool save_at_rest;

uint32_t next_loop_text_ms, next_sensor_text_ms;
bool ctl_valid;  // the autopilot's last demands, held until the next attitude sample
uint8_t ctl_mode;
uint32_t ctl_ms;
uint32_t ahrs_samples, ctl_samples;  // attitude updates so far, and at the laws' last run
float ctl_demands[3];
uint8_t led_phase;

// --- outgoing ---------------------------------------------------------------------------

bool push_reply(uint8_t kind, uint16_t a = 0, uint8_t b = 0, uint32_t t = 0) {
    if (r_count == N_REPLIES) {
        replies_dropped++;
        return false;
    }
    Reply &r = replies[(r_head + r_count) % N_REPLIES];
    r.kind = kind;
    r.a = a;
    r.b = b;
    r.t = t;
    r_count++;
    return true;
}

bool reply_pending(uint8_t kind) {
    for (uint8_t i = 0; i < r_count; i++)
        if (replies[(r_head + i) % N_REPLIES].kind == kind) return true;
    return false;
}

void say_raw(uint8_t sev, const char *s) {
    if (t_count == N_TEXTS || r_count == N_REPLIES) {
        replies_dropped++;
        return;
    }
    Text &t = texts[(t_head + t_count) % N_TEXTS];
    t.sev = sev;
    strncpy(t.s, s, sizeof(t.s) - 1);
    t.s[sizeof(t.s) - 1] = 0;
    t_count++;
    push_reply(R_TEXT);
}

void say(uint8_t sev, const char *fmt_P, ...) {
    char buf[MAVLINK_MSG_STATUSTEXT_FIELD_TEXT_LEN + 1];
    va_list ap;
    va_start(ap, fmt_P);
    pgm_vsnprintf(buf, sizeof(buf), fmt_P, ap);
    va_end(ap);
    say_raw(sev, buf);
}

bool room(uint16_t payload_len, bool telemetry) {
    uint16_t need = payload_len + FRAME_OVERHEAD;
    uint16_t free_b = hal::uart_tx_free();
    if (free_b < need) return false;
    // Telemetry keeps half the ring for replies: a full line falls behind, it never bursts.
    return !telemetry || free_b - need >= hal::uart_tx_size() / 2;
}

bool fresh(bool have, uint32_t t_ms, uint32_t now_ms) { return have && now_ms - t_ms <= STALE_MS; }

bool attitude_fresh(uint32_t now) {
    return ahrs.initialised && (hil_active ? fresh(hil_have, hil_ms, now) : fresh(imu_have, imu_ms, now));
}
bool pressure_fresh(uint32_t now) {
    return hil_active ? fresh(hil_have, hil_ms, now) : fresh(baro_have, baro_ms, now);
}
float pressure_hPa() { return hil_active ? hil_hPa : baro_hPa; }
float pressure_temp_c() { return hil_active ? hil_temp_c : baro_temp_c; }

int16_t i16(float v) {
    if (!(v > -32768.0f)) return -32768;  // also NaN
    if (v > 32767.0f) return 32767;
    return (int16_t)lroundf(v);
}

void send_heartbeat() {
    uint8_t base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (armed ? MAV_MODE_FLAG_SAFETY_ARMED : 0);
    uint8_t st = fs.active() ? MAV_STATE_CRITICAL : (armed ? MAV_STATE_ACTIVE : MAV_STATE_STANDBY);
    mavlink_msg_heartbeat_send(MAVLINK_COMM_0, MAV_TYPE_SUBMARINE, MAV_AUTOPILOT_GENERIC, base, mode, st);
}

bool prearm_ok(uint32_t now);

// SYS_STATUS bits as rov_hil.firmware_sim.gcs.sensor_bits has them, with the bus's truth: present =
// what the board has (the sensors found at boot or since, or in HIL the HIL_SENSOR stream),
// the AHRS, relays, supply, pre-arm checks and the heading and depth laws; enabled = the
// sensors in use and the laws the mode runs (the relays while armed); healthy = all of it
// but sensors gone stale and a failing pre-arm check, and the geofence bit (no fence: none
// breached; MAVProxy reads an unhealthy fence bit as a breach).
void send_sys_status() {
    uint32_t now = hal::millis();
    const uint32_t GYRO_ACCEL = MAV_SYS_STATUS_SENSOR_3D_GYRO | MAV_SYS_STATUS_SENSOR_3D_ACCEL;
    const uint32_t MAG = MAV_SYS_STATUS_SENSOR_3D_MAG, PRESSURE = MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE;
    const uint32_t MOTORS = MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS, BATTERY = MAV_SYS_STATUS_SENSOR_BATTERY,
                   AHRS = MAV_SYS_STATUS_AHRS, PREARM = MAV_SYS_STATUS_PREARM_CHECK, FENCE = MAV_SYS_STATUS_GEOFENCE;
    const uint32_t ATT = MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION, YAW = MAV_SYS_STATUS_SENSOR_YAW_POSITION,
                   Z = MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL;
    uint32_t sensors = 0, fresh_bits = 0;
    if (hil_active) {
        sensors = GYRO_ACCEL | MAG | PRESSURE;
        if (fresh(hil_have, hil_ms, now)) fresh_bits = sensors;
    } else {
        if (mpu.present) sensors |= GYRO_ACCEL;
        if (ak.present) sensors |= MAG;
        if (ms.present && ms.crc_ok) sensors |= PRESSURE;
        if (mpu.healthy && fresh(imu_have, imu_ms, now)) fresh_bits |= GYRO_ACCEL;
        if (ak.healthy && fresh(mag_have, mag_ms, now)) fresh_bits |= MAG;
        if (ms.healthy && fresh(baro_have, baro_ms, now)) fresh_bits |= PRESSURE;
    }
    uint32_t present = sensors | AHRS | MOTORS | BATTERY | PREARM | ATT | YAW | Z;
    uint32_t enabled = sensors | AHRS | BATTERY | PREARM | (armed ? MOTORS : 0u);
    if (mode == MODE_STABILIZE || mode == MODE_ALT_HOLD || mode == MODE_SURFACE) enabled |= ATT | YAW;
    if (mode == MODE_ALT_HOLD || mode == MODE_SURFACE) enabled |= Z;
    uint32_t health = (present | FENCE) & ~(sensors & ~fresh_bits);
    if (!attitude_fresh(now)) health &= ~AHRS;
    if (!batt_have) health &= ~BATTERY;
    if (!armed && !prearm_ok(now)) health &= ~PREARM;  // "always healthy when armed" (MAVLink)
    uint32_t errors = crc_errors + unknown_ids + sign_rejects + truncated + hal::uart_rx_overruns();
    uint16_t mv = batt_have ? (uint16_t)clampf(batt_V * 1000.0f, 0, 65534) : 0;
    float busy = 100.0f - sched.stats.last_idle_pct;
    mavlink_msg_sys_status_send(MAVLINK_COMM_0, present, enabled, health, (uint16_t)(busy * 10.0f), mv, -1, -1,
                                drop_rate_comm, (uint16_t)(errors > 65535 ? 65535 : errors), hil_active ? 1 : 0,
                                0, 0, 0, 0, 0, 0);
}

void send_home() {
    const float q[4] = {1.0f, 0.0f, 0.0f, 0.0f};
    mavlink_msg_home_position_send(MAVLINK_COMM_0, 0, 0, 0, 0.0f, 0.0f, home_set ? home_z_m : 0.0f, q, 0.0f, 0.0f,
                                   0.0f, home_t_us);
}

void send_attitude(uint32_t now) {
    mavlink_msg_attitude_send(MAVLINK_COMM_0, now, ahrs.roll, ahrs.pitch, ahrs.yaw, ahrs.rates.x, ahrs.rates.y,
                              ahrs.rates.z);
}

void send_scaled_imu(uint32_t now) {
    const Vec3 &a = hil_active ? hil_acc : mpu.acc_m_s2;
    const Vec3 &g = hil_active ? hil_gyro : mpu.gyro_rad_s;
    Vec3 m = hil_active ? hil_mag : ak.mag_gauss;
    if (!hil_active && !mag_have) m.x = m.y = m.z = 0.0f;
    const float mg = 1000.0f / G0_M_S2;
    mavlink_msg_scaled_imu_send(MAVLINK_COMM_0, now, i16(a.x * mg), i16(a.y * mg), i16(a.z * mg), i16(g.x * 1000.0f),
                                i16(g.y * 1000.0f), i16(g.z * 1000.0f), i16(m.x * 1000.0f), i16(m.y * 1000.0f),
                                i16(m.z * 1000.0f), 0);
}

void send_pressure(uint32_t now) {
    mavlink_msg_scaled_pressure2_send(MAVLINK_COMM_0, now, pressure_hPa(), 0.0f, i16(pressure_temp_c() * 100.0f), 0);
}

void send_servo_values(uint32_t t_us, uint16_t a, uint16_t b, uint16_t c) {
    mavlink_msg_servo_output_raw_send(MAVLINK_COMM_0, t_us, 0, a, b, c, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0);
}

void send_servo(uint32_t t_us) { send_servo_values(t_us, contacts.servo_us(0), contacts.servo_us(1), contacts.servo_us(2)); }

// The pins' servo values packed in 2 bits each (0: 1500, 1: 1900, 2: 1100), so a report
// waiting in the queue still shows the pins of its own tick.
uint8_t pack_servo() {
    uint8_t v = 0;
    for (uint8_t i = 0; i < 3; i++) {
        uint16_t us = contacts.servo_us(i);
        v |= (uint8_t)((us == 1900 ? 1 : us == 1100 ? 2 : 0) << (2 * i));
    }
    return v;
}

uint16_t unpack_servo(uint8_t v, uint8_t i) {
    uint8_t k = (v >> (2 * i)) & 3;
    return k == 1 ? 1900 : k == 2 ? 1100 : 1500;
}

void send_vfr_hud() {
    float deg = ahrs.yaw * (180.0f / PI_F);
    int16_t heading = (int16_t)lroundf(deg);
    heading = (int16_t)(((heading % 360) + 360) % 360);
    mavlink_msg_vfr_hud_send(MAVLINK_COMM_0, 0.0f, 0.0f, heading, 0, -dnav.depth_m, -dnav.rate_m_s);
}

void send_param(uint16_t index) {
    char name[PARAM_NAME_LEN + 1];
    param_name((uint8_t)index, name);
    mavlink_msg_param_value_send(MAVLINK_COMM_0, name, param_get((uint8_t)index), MAV_PARAM_TYPE_REAL32, P_COUNT, index);
}

void send_autopilot_version() {
    uint8_t custom[8] = {0};
    uint8_t uid2[18] = {0};
    uint64_t caps = MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | MAV_PROTOCOL_CAPABILITY_MAVLINK2;
    // flight_sw_version: major.minor.patch.type (FIRMWARE_VERSION_TYPE_OFFICIAL = 255)
    mavlink_msg_autopilot_version_send(MAVLINK_COMM_0, caps, 0x010000FFu, 0, 0, 2560, custom, custom, custom, 0, 0,
                                       0, uid2);
}

uint16_t payload_len(const Reply &r) {
    switch (r.kind) {
    case R_TEXT: return MAVLINK_MSG_ID_STATUSTEXT_LEN;
    case R_ACK: return MAVLINK_MSG_ID_COMMAND_ACK_LEN;
    case R_PARAM: return MAVLINK_MSG_ID_PARAM_VALUE_LEN;
    case R_HEARTBEAT: return MAVLINK_MSG_ID_HEARTBEAT_LEN;
    case R_SYS_STATUS: return MAVLINK_MSG_ID_SYS_STATUS_LEN;
    case R_SERVO: return MAVLINK_MSG_ID_SERVO_OUTPUT_RAW_LEN;
    case R_AUTOPILOT_VERSION: return MAVLINK_MSG_ID_AUTOPILOT_VERSION_LEN;
    case R_HOME: return MAVLINK_MSG_ID_HOME_POSITION_LEN;
    case R_MISSION_COUNT: return MAVLINK_MSG_ID_MISSION_COUNT_LEN;
    case R_MISSION_ACK: return MAVLINK_MSG_ID_MISSION_ACK_LEN;
    default: return MAVLINK_MSG_ID_SYS_STATUS_LEN;  // the largest of the plan's messages
    }
}

void send_plan_message(uint16_t msgid, uint32_t now) {
    switch (msgid) {
    case MAVLINK_MSG_ID_HEARTBEAT: send_heartbeat(); break;
    case MAVLINK_MSG_ID_SYS_STATUS: send_sys_status(); break;
    case MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: send_servo(hal::micros()); break;
    case MAVLINK_MSG_ID_VFR_HUD: send_vfr_hud(); break;
    case MAVLINK_MSG_ID_ATTITUDE: if (attitude_fresh(now)) send_attitude(now); break;
    case MAVLINK_MSG_ID_SCALED_IMU: if (attitude_fresh(now)) send_scaled_imu(now); break;
    case MAVLINK_MSG_ID_SCALED_PRESSURE2: if (pressure_fresh(now)) send_pressure(now); break;
    default: break;
    }
}

bool is_plan_message(uint32_t id) {
    return id == MAVLINK_MSG_ID_HEARTBEAT || id == MAVLINK_MSG_ID_SYS_STATUS || id == MAVLINK_MSG_ID_SERVO_OUTPUT_RAW ||
           id == MAVLINK_MSG_ID_VFR_HUD || id == MAVLINK_MSG_ID_ATTITUDE || id == MAVLINK_MSG_ID_SCALED_IMU ||
           id == MAVLINK_MSG_ID_SCALED_PRESSURE2;
}

// --- commands, modes, parameters -------------------------------------------------------

const char *mode_name_P(uint8_t m) {
    switch (m) {
    case MODE_STABILIZE: return FSTR("STABILIZE");
    case MODE_ALT_HOLD: return FSTR("ALT_HOLD");
    case MODE_AUTO: return FSTR("AUTO");
    case MODE_GUIDED: return FSTR("GUIDED");
    case MODE_SURFACE: return FSTR("SURFACE");
    case MODE_POSHOLD: return FSTR("POSHOLD");
    case MODE_MANUAL: return FSTR("MANUAL");
    default: return 0;
    }
}

void mode_name(uint8_t m, char *out, uint8_t n) {
    const char *p = mode_name_P(m);
    uint8_t i = 0;
    if (p)
        for (; i + 1 < n && pgm_u8(p + i); i++) out[i] = (char)pgm_u8(p + i);
    out[i] = 0;
}

void save_counters(uint32_t now, bool force = false) {
    bool changed = force;
    for (uint8_t i = 0; i < N_RELAY_PINS; i++) changed |= contacts.ops[i] != saved_ops[i];
    if (!changed) return;
    cslot.seq++;
    for (uint8_t i = 0; i < N_RELAY_PINS; i++) cslot.ops[i] = saved_ops[i] = contacts.ops[i];
    cslot.spare = 0;
    cslot.crc = crc16_ccitt(0xFFFF, (const uint8_t *)&cslot, offsetof(CounterSlot, crc));
    cslot_index = (uint8_t)((cslot_index + 1) % EE_COUNTER_SLOTS);
    storage_queue(EE_COUNTERS + cslot_index * EE_COUNTER_SLOT_SIZE, &cslot, sizeof(cslot));
    last_counter_save_ms = now;
    counter_saves++;
}

void load_counters() {
    bool found = false;
    CounterSlot s;
    for (uint8_t i = 0; i < EE_COUNTER_SLOTS; i++) {
        storage_read(EE_COUNTERS + i * EE_COUNTER_SLOT_SIZE, &s, sizeof(s));
        if (s.crc != crc16_ccitt(0xFFFF, (const uint8_t *)&s, offsetof(CounterSlot, crc))) continue;
        if (!found || s.seq > cslot.seq) {
            cslot = s;
            cslot_index = i;
            found = true;
        }
    }
    if (!found) {
        memset(&cslot, 0, sizeof(cslot));
        cslot_index = EE_COUNTER_SLOTS - 1;
    }
    for (uint8_t i = 0; i < N_RELAY_PINS; i++) contacts.ops[i] = saved_ops[i] = cslot.ops[i];
}

void store_signing() {
    simg.crc = crc16_ccitt(0xFFFF, (const uint8_t *)&simg, offsetof(SignImage, crc));
    storage_queue(EE_SIGNING, &simg, sizeof(simg));
}

bool accept_unsigned(const mavlink_status_t *status, uint32_t msgid) {
    // As firmware_sim: HEARTBEAT and requests for data may come unsigned.
    return msgid == MAVLINK_MSG_ID_HEARTBEAT || msgid == MAVLINK_MSG_ID_PARAM_REQUEST_LIST ||
           msgid == MAVLINK_MSG_ID_PARAM_REQUEST_READ || msgid == MAVLINK_MSG_ID_REQUEST_DATA_STREAM;
}

void signing_enable(bool on) {
    signing_on = on;
    if (on) {
        memcpy(signing.secret_key, simg.key, sizeof(signing.secret_key));
        signing.link_id = 0;
        signing.flags = 0;  // verify only: the AVR cannot afford to sign its telemetry (INTERFACE.md)
        if (simg.timestamp > signing.timestamp) signing.timestamp = simg.timestamp;
        signing.accept_unsigned_callback = accept_unsigned;
        rxstatus.signing = &signing;
        rxstatus.signing_streams = &streams;
    } else {
        rxstatus.signing = 0;
        rxstatus.signing_streams = 0;
    }
}

void load_signing() {
    storage_read(EE_SIGNING, &simg, sizeof(simg));
    bool ok = simg.magic[0] == 0x53 && simg.magic[1] == 0x4B &&
              simg.crc == crc16_ccitt(0xFFFF, (const uint8_t *)&simg, offsetof(SignImage, crc));
    if (!ok) memset(&simg, 0, sizeof(simg));
    signing.timestamp = 0;
    signing_enable(ok);
}

// Levels to pins through the contact sequencer, and the report of any ENABLE change.
void apply_outputs(uint32_t now) {
    int8_t levels[3] = {bank.level(0), bank.level(1), bank.level(2)};
    bool lights = armed && lights_req && !fs.active();
    bool changed = contacts.step(hal::micros(), levels, lights);
    hal::relays_write(contacts.porta());
    if (changed) {
        // Reported in the tick of the change, stamped with the pin write, ahead of any
        // periodic report (task_telemetry skips its own while this one waits).
        servo_time_us = hal::micros();
        push_reply(R_SERVO, 0, pack_servo(), servo_time_us);
    }
    if (save_at_rest && contacts.all_low()) {
        save_at_rest = false;
        save_counters(now);
    }
}

void disarm(const char *text_P) {
    uint32_t now = hal::millis();
    if (armed) {
        armed = false;
        if (text_P) say(MAV_SEVERITY_INFO, text_P);
    }
    bank.force_off(now);
    lights_req = false;
    save_at_rest = true;  // once every contact is open: the counts include the disarm itself
    apply_outputs(now);   // ENABLE drops now, reported before the command's ACK
    if (signing_on && signing.timestamp > simg.timestamp) {
        simg.timestamp = signing.timestamp;
        store_signing();
    }
}

void handle_events(const FsEvent *ev, uint8_t n) {
    for (uint8_t i = 0; i < n; i++) {
        char buf[MAVLINK_MSG_STATUSTEXT_FIELD_TEXT_LEN + 1];
        fs_event_text(ev[i], buf, sizeof(buf));
        bool serious = ev[i].kind == FS_GCS || ev[i].kind == FS_PILOT;
        say_raw(serious ? MAV_SEVERITY_CRITICAL : MAV_SEVERITY_NOTICE, buf);
        if (ev[i].neutral) pilot = Pilot{0, 0, 500, 0};
        if (ev[i].disarm) disarm(0);
    }
}

bool sensors_missing() { return !mpu.present || !ms.present || !ms.crc_ok; }

// What arm() checks, without its words (SYS_STATUS's pre-arm bit).
bool prearm_ok(uint32_t now) {
    if (hil_active) {
        if (!fresh(hil_have, hil_ms, now)) return false;
    } else if (!mpu.present || !mpu.healthy || !fresh(imu_have, imu_ms, now) || !ms.present || !ms.crc_ok ||
               !ms.healthy || !fresh(baro_have, baro_ms, now)) {
        return false;
    }
    float min_v = g_param[P_BATT_ARM_V];
    return !(min_v > 0 && (!batt_have || batt_V < min_v));
}

uint8_t arm(uint32_t now) {
    if (hil_active) {
        if (!fresh(hil_have, hil_ms, now)) {
            say(MAV_SEVERITY_CRITICAL, FSTR("Arm refused: no HIL_SENSOR (HIL bridge running?)"));
            return MAV_RESULT_DENIED;
        }
    } else {
        if (!mpu.present) {
            say(MAV_SEVERITY_CRITICAL, FSTR("Arm refused: IMU missing (MPU-9250)"));
            return MAV_RESULT_DENIED;
        }
        if (!mpu.healthy || !fresh(imu_have, imu_ms, now)) {
            say(MAV_SEVERITY_CRITICAL, FSTR("Arm refused: IMU not healthy"));
            return MAV_RESULT_DENIED;
        }
        if (!ms.present || !ms.crc_ok) {
            say(MAV_SEVERITY_CRITICAL, FSTR("Arm refused: depth sensor missing (MS5837)"));
            return MAV_RESULT_DENIED;
        }
        if (!ms.healthy || !fresh(baro_have, baro_ms, now)) {
            say(MAV_SEVERITY_CRITICAL, FSTR("Arm refused: depth sensor not healthy"));
            return MAV_RESULT_DENIED;
        }
    }
    float min_v = g_param[P_BATT_ARM_V];
    if (min_v > 0 && (!batt_have || batt_V < min_v)) {
        say(MAV_SEVERITY_CRITICAL, FSTR("Arm refused: battery %.1f V < %g"), (double)batt_V, (double)min_v);
        return MAV_RESULT_DENIED;
    }
    if (!armed) {
        armed = true;
        pilot = Pilot{0, 0, 500, 0};
        fs.armed(now);
        autopilot.reset();  // hold the heading and depth of the moment of arming
        ctl_valid = false;
        char name[12];
        mode_name(mode, name, sizeof(name));
        say(MAV_SEVERITY_INFO, FSTR("Armed in %s"), name);
    }
    return MAV_RESULT_ACCEPTED;
}

// Python's str() of the float firmware_sim prints in its refusal: 7.0, 7.5, nan.
void float_words(float v, char *out, uint8_t n) {
    if (isnan(v)) text_format(out, n, FSTR("nan"));
    else if (is_finite(v) && v == floorf(v) && fabsf(v) < 1e15f) text_format(out, n, FSTR("%.1f"), (double)v);
    else text_format(out, n, FSTR("%g"), (double)v);
}

uint8_t set_mode(float custom, bool from_float) {
    char words[20];
    bool whole = is_finite(custom) && custom == floorf(custom) && custom >= 0 && custom < 256;
    uint8_t m = whole ? (uint8_t)custom : 255;
    if (!whole || !mode_name_P(m)) {
        if (from_float) float_words(custom, words, sizeof(words));
        else text_format(words, sizeof(words), FSTR("%lu"), (unsigned long)custom);
        say(MAV_SEVERITY_WARNING, FSTR("Mode change refused: unknown mode %s"), words);
        return MAV_RESULT_DENIED;
    }
    char name[12];
    mode_name(m, name, sizeof(name));
    if (m == MODE_AUTO || m == MODE_GUIDED || m == MODE_POSHOLD) {
        say(MAV_SEVERITY_WARNING, FSTR("Mode %s refused: no position source"), name);
        return MAV_RESULT_DENIED;
    }
    if (m != mode) {
        mode = m;
        say(MAV_SEVERITY_INFO, FSTR("Mode %s"), name);
    }
    return MAV_RESULT_ACCEPTED;
}

bool for_us(uint8_t sys, uint8_t comp) {
    return (sys == 0 || sys == VEHICLE_SYSTEM) && (comp == 0 || comp == VEHICLE_COMPONENT);
}

void command_long(const mavlink_command_long_t &c, uint32_t now) {
    uint8_t result;
    bool then_version = false, then_msg = false;
    uint16_t msg_id = 0;
    switch (c.command) {
    case MAV_CMD_COMPONENT_ARM_DISARM:
        if (c.param1 == 1.0f) {
            result = arm(now);
        } else if (c.param1 == 0.0f) {
            disarm(FSTR("Disarmed by GCS"));
            result = MAV_RESULT_ACCEPTED;
        } else {
            char w[20];
            text_format(w, sizeof(w), FSTR("%g"), (double)c.param1);
            if (isnan(c.param1)) text_format(w, sizeof(w), FSTR("nan"));
            say(MAV_SEVERITY_WARNING, FSTR("Arm/disarm refused: param1 %s not 1 or 0"), w);
            result = MAV_RESULT_DENIED;
        }
        break;
    case MAV_CMD_DO_SET_MODE:
        result = set_mode(c.param2, true);
        break;
    case MAV_CMD_DO_SET_RELAY:
        if (c.param1 != 0.0f || !(c.param2 == 0.0f || c.param2 == 1.0f)) {
            say(MAV_SEVERITY_WARNING, FSTR("Relay command refused: only relay 0 (lights) 0/1"));
            result = MAV_RESULT_DENIED;
        } else if (!armed && c.param2 == 1.0f) {
            say(MAV_SEVERITY_WARNING, FSTR("Lights refused: disarmed"));
            result = MAV_RESULT_DENIED;
        } else {
            lights_req = c.param2 == 1.0f;
            result = MAV_RESULT_ACCEPTED;
        }
        break;
    case MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
        result = MAV_RESULT_ACCEPTED;
        then_version = true;
        break;
    case MAV_CMD_GET_HOME_POSITION:  // MAVProxy asks every 2 s until it has one
        result = MAV_RESULT_ACCEPTED;
        then_msg = true;
        msg_id = MAVLINK_MSG_ID_HOME_POSITION;
        break;
    case MAV_CMD_REQUEST_MESSAGE: {
        float p = c.param1;
        uint32_t id = (is_finite(p) && p >= 0 && p < 100000.0f && p == floorf(p)) ? (uint32_t)p : 0xFFFFFFFFu;
        if (id == MAVLINK_MSG_ID_AUTOPILOT_VERSION) {
            result = MAV_RESULT_ACCEPTED;
            then_version = true;
        } else if (is_plan_message(id) || id == MAVLINK_MSG_ID_HOME_POSITION) {
            result = MAV_RESULT_ACCEPTED;
            then_msg = true;
            msg_id = (uint16_t)id;
        } else {
            char w[20];
            float_words(p, w, sizeof(w));
            if (id != 0xFFFFFFFFu) text_format(w, sizeof(w), FSTR("%lu"), (unsigned long)id);
            say(MAV_SEVERITY_NOTICE, FSTR("Message %s not available"), w);
            result = MAV_RESULT_UNSUPPORTED;
        }
        break;
    }
    default: {
        result = MAV_RESULT_UNSUPPORTED;
        bool seen = false;
        for (uint8_t i = 0; i < n_unsupported; i++) seen |= unsupported[i] == c.command;
        if (!seen) {
            if (n_unsupported < N_UNSUPPORTED) unsupported[n_unsupported++] = c.command;
            say(MAV_SEVERITY_NOTICE, FSTR("Command %u not supported"), (unsigned)c.command);
        }
    }
    }
    push_reply(R_ACK, c.command, result);
    if (then_version) push_reply(R_AUTOPILOT_VERSION);
    if (then_msg) push_reply(msg_id == MAVLINK_MSG_ID_HOME_POSITION ? R_HOME : R_MSG, msg_id);
}

void param_set_msg(const mavlink_param_set_t &p) {
    int8_t id = param_find(p.param_id, sizeof(p.param_id));
    if (id < 0) {
        char name[PARAM_NAME_LEN + 1];
        memcpy(name, p.param_id, PARAM_NAME_LEN);
        name[PARAM_NAME_LEN] = 0;
        say(MAV_SEVERITY_WARNING, FSTR("unknown parameter %s"), name);
        return;
    }
    char why[MAVLINK_MSG_STATUSTEXT_FIELD_TEXT_LEN + 1];
    if (!param_set((uint8_t)id, p.param_value, why, sizeof(why))) say_raw(MAV_SEVERITY_WARNING, why);
    push_reply(R_PARAM, (uint16_t)id);  // the new value, or the old one when refused
}

void param_read_msg(const mavlink_param_request_read_t &p) {
    if (p.param_index >= 0) {
        if (p.param_index < P_COUNT) push_reply(R_PARAM, (uint16_t)p.param_index);
        else say(MAV_SEVERITY_WARNING, FSTR("no parameter with index %d"), (int)p.param_index);
        return;
    }
    int8_t id = param_find(p.param_id, sizeof(p.param_id));
    if (id >= 0) {
        push_reply(R_PARAM, (uint16_t)id);
    } else {
        char name[PARAM_NAME_LEN + 1];
        memcpy(name, p.param_id, PARAM_NAME_LEN);
        name[PARAM_NAME_LEN] = 0;
        say(MAV_SEVERITY_WARNING, FSTR("unknown parameter %s"), name);
    }
}

void hil_sensor_msg(const mavlink_hil_sensor_t &h, uint32_t now) {
    float v[10] = {h.xacc, h.yacc, h.zacc, h.xgyro, h.ygyro, h.zgyro, h.xmag, h.ymag, h.zmag, h.abs_pressure};
    for (uint8_t i = 0; i < 10; i++)
        if (!is_finite(v[i])) return;
    float dt = hil_have ? (now - hil_ms) * 0.001f : 0.0f;
    dt = clampf(dt, 0.0f, 0.1f);
    hil_acc = Vec3{h.xacc, h.yacc, h.zacc};
    hil_gyro = Vec3{h.xgyro, h.ygyro, h.zgyro};
    hil_mag = Vec3{h.xmag, h.ymag, h.zmag};
    hil_hPa = h.abs_pressure;
    hil_temp_c = is_finite(h.temperature) ? h.temperature : 20.0f;
    ahrs.update(dt, hil_acc, hil_gyro, hil_mag, true);
    ahrs_samples++;
    dnav.update(now, depth_from_pressure_m(hil_hPa));
    note_home(dnav.depth_m);
    hil_ms = now;
    hil_have = true;
    if (!hil_active) {
        hil_active = true;
        say(MAV_SEVERITY_NOTICE, FSTR("HIL: sensors from HIL_SENSOR"));
    }
}

void setup_signing_msg(const mavlink_setup_signing_t &s) {
    if (!for_us(s.target_system, s.target_component)) return;
    bool zero = true;
    for (uint8_t i = 0; i < 32; i++) zero &= s.secret_key[i] == 0;
    // With a key set, this frame reached us only because it verified with that key.
    if (zero) {
        memset(&simg, 0, sizeof(simg));
        store_signing();
        signing_enable(false);
        say(MAV_SEVERITY_NOTICE, FSTR("Signing key cleared"));
        return;
    }
    simg.magic[0] = 0x53;
    simg.magic[1] = 0x4B;
    memcpy(simg.key, s.secret_key, 32);
    uint64_t ts = s.initial_timestamp > signing.timestamp ? s.initial_timestamp : signing.timestamp;
    simg.timestamp = ts;
    signing.timestamp = ts;
    memset(&streams, 0, sizeof(streams));
    store_signing();
    signing_enable(true);
    say(MAV_SEVERITY_NOTICE, FSTR("Signing key set"));
}

void handle(const mavlink_message_t &m, uint32_t now) {
    if (m.sysid == VEHICLE_SYSTEM && m.compid == VEHICLE_COMPONENT) return;  // our own echo
    switch (m.msgid) {
    case MAVLINK_MSG_ID_HEARTBEAT: {
        if (mavlink_msg_heartbeat_get_type(&m) == MAV_TYPE_GCS) {
            FsEvent ev[2];
            handle_events(ev, fs.gcs_heartbeat(now, ev));
        }
        break;
    }
    case MAVLINK_MSG_ID_MANUAL_CONTROL: {
        mavlink_manual_control_t mc;
        mavlink_msg_manual_control_decode(&m, &mc);
        if (mc.target != 0 && mc.target != VEHICLE_SYSTEM) break;
        pilot.x = (int16_t)clampf(mc.x, -1000, 1000);
        pilot.y = (int16_t)clampf(mc.y, -1000, 1000);
        pilot.z = (int16_t)clampf(mc.z, 0, 1000);
        pilot.r = (int16_t)clampf(mc.r, -1000, 1000);
        FsEvent ev[2];
        handle_events(ev, fs.pilot_input(now, ev));
        break;
    }
    case MAVLINK_MSG_ID_COMMAND_LONG: {
        mavlink_command_long_t c;
        mavlink_msg_command_long_decode(&m, &c);
        if (for_us(c.target_system, c.target_component)) command_long(c, now);
        break;
    }
    case MAVLINK_MSG_ID_SET_MODE: {
        mavlink_set_mode_t s;
        mavlink_msg_set_mode_decode(&m, &s);
        if (s.target_system == 0 || s.target_system == VEHICLE_SYSTEM) set_mode((float)s.custom_mode, false);
        break;
    }
    case MAVLINK_MSG_ID_PARAM_SET: {
        mavlink_param_set_t p;
        mavlink_msg_param_set_decode(&m, &p);
        if (for_us(p.target_system, p.target_component)) param_set_msg(p);
        break;
    }
    case MAVLINK_MSG_ID_PARAM_REQUEST_LIST: {
        mavlink_param_request_list_t p;
        mavlink_msg_param_request_list_decode(&m, &p);
        if (for_us(p.target_system, p.target_component)) param_stream = 0;
        break;
    }
    case MAVLINK_MSG_ID_PARAM_REQUEST_READ: {
        mavlink_param_request_read_t p;
        mavlink_msg_param_request_read_decode(&m, &p);
        if (for_us(p.target_system, p.target_component)) param_read_msg(p);
        break;
    }
    case MAVLINK_MSG_ID_HIL_SENSOR: {
        mavlink_hil_sensor_t h;
        mavlink_msg_hil_sensor_decode(&m, &h);
        hil_sensor_msg(h, now);
        break;
    }
    case MAVLINK_MSG_ID_MISSION_REQUEST_LIST: {
        mavlink_mission_request_list_t r;
        mavlink_msg_mission_request_list_decode(&m, &r);
        if (for_us(r.target_system, r.target_component))
            push_reply(R_MISSION_COUNT, (uint16_t)(m.sysid << 8 | m.compid), r.mission_type);
        break;
    }
    case MAVLINK_MSG_ID_MISSION_COUNT: {  // an upload: the board flies no missions
        mavlink_mission_count_t c;
        mavlink_msg_mission_count_decode(&m, &c);
        if (for_us(c.target_system, c.target_component)) {
            say(MAV_SEVERITY_WARNING, FSTR("Mission refused: no position source"));
            push_reply(R_MISSION_ACK, (uint16_t)(m.sysid << 8 | m.compid), c.mission_type, MAV_MISSION_DENIED);
        }
        break;
    }
    case MAVLINK_MSG_ID_MISSION_CLEAR_ALL: {
        mavlink_mission_clear_all_t c;
        mavlink_msg_mission_clear_all_decode(&m, &c);
        if (for_us(c.target_system, c.target_component))
            push_reply(R_MISSION_ACK, (uint16_t)(m.sysid << 8 | m.compid), c.mission_type, MAV_MISSION_ACCEPTED);
        break;
    }
    case MAVLINK_MSG_ID_SETUP_SIGNING: {
        mavlink_setup_signing_t s;
        mavlink_msg_setup_signing_decode(&m, &s);
        setup_signing_msg(s);
        break;
    }
    default:
        break;
    }
}

void note_reject(const mavlink_message_t &m) {
    sign_rejects++;
    uint8_t kind = REJ_UNSIGNED;
    if (m.incompat_flags & MAVLINK_IFLAG_SIGNED)
        kind = signing.last_status == MAVLINK_SIGNING_STATUS_BAD_SIGNATURE ? REJ_BAD : REJ_REPLAY;
    for (uint8_t i = 0; i < n_rejects; i++) {
        if (rejects[i].kind == kind && rejects[i].msgid == m.msgid) {
            rejects[i].n++;
            return;
        }
    }
    if (n_rejects < N_REJECT_KINDS) {
        rejects[n_rejects].kind = kind;
        rejects[n_rejects].msgid = m.msgid;
        rejects[n_rejects].n = 1;
        n_rejects++;
    }
}

struct MsgName { uint16_t id; char name[32]; };
const MsgName MSG_NAMES[] PROGMEM = {
    {MAVLINK_MSG_ID_HEARTBEAT, "HEARTBEAT"}, {MAVLINK_MSG_ID_SET_MODE, "SET_MODE"},
    {MAVLINK_MSG_ID_PARAM_REQUEST_READ, "PARAM_REQUEST_READ"}, {MAVLINK_MSG_ID_PARAM_REQUEST_LIST, "PARAM_REQUEST_LIST"},
    {MAVLINK_MSG_ID_PARAM_SET, "PARAM_SET"}, {MAVLINK_MSG_ID_MANUAL_CONTROL, "MANUAL_CONTROL"},
    {MAVLINK_MSG_ID_COMMAND_LONG, "COMMAND_LONG"}, {MAVLINK_MSG_ID_COMMAND_INT, "COMMAND_INT"},
    {MAVLINK_MSG_ID_HIL_SENSOR, "HIL_SENSOR"}, {MAVLINK_MSG_ID_SETUP_SIGNING, "SETUP_SIGNING"},
    {MAVLINK_MSG_ID_MISSION_COUNT, "MISSION_COUNT"}, {MAVLINK_MSG_ID_MISSION_ITEM_INT, "MISSION_ITEM_INT"},
    {MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED, "SET_POSITION_TARGET_LOCAL_NED"},
};

void msg_name(uint32_t id, char *out, uint8_t n) {
    for (uint8_t i = 0; i < sizeof(MSG_NAMES) / sizeof(MSG_NAMES[0]); i++) {
        if (pgm_u16(&MSG_NAMES[i].id) == id) {
            uint8_t k = 0;
            for (; k + 1 < n && k < sizeof(MSG_NAMES[i].name) && pgm_u8(&MSG_NAMES[i].name[k]); k++)
                out[k] = (char)pgm_u8(&MSG_NAMES[i].name[k]);
            out[k] = 0;
            return;
        }
    }
    text_format(out, n, FSTR("msg %lu"), (unsigned long)id);
}

void announce_rejects(uint32_t now) {
    if (!n_rejects || (int32_t)(now - next_reject_note_ms) < 0) return;
    for (uint8_t i = 0; i < n_rejects; i++) {
        char name[24];
        msg_name(rejects[i].msgid, name, sizeof(name));
        if (rejects[i].kind == REJ_UNSIGNED)
            say(MAV_SEVERITY_WARNING, FSTR("Signing refused %u: unsigned %s"), (unsigned)rejects[i].n, name);
        else if (rejects[i].kind == REJ_BAD)
            say(MAV_SEVERITY_WARNING, FSTR("Signing refused %u: bad signature %s"), (unsigned)rejects[i].n, name);
        else
            say(MAV_SEVERITY_WARNING, FSTR("Signing refused %u: replayed %s"), (unsigned)rejects[i].n, name);
    }
    n_rejects = 0;
    next_reject_note_ms = now + 1000;
}

void say_missing_sensors() {
    if (!mpu.present) say(MAV_SEVERITY_CRITICAL, FSTR("IMU missing: no MPU-9250 at 0x68"));
    if (!ak.present) say(MAV_SEVERITY_CRITICAL, FSTR("Magnetometer missing: no AK8963 at 0x0C"));
    if (!ms.present) say(MAV_SEVERITY_CRITICAL, FSTR("Depth sensor missing: no MS5837 at 0x76"));
    else if (!ms.crc_ok) say(MAV_SEVERITY_CRITICAL, FSTR("Depth sensor PROM CRC bad"));
}

// A cable fixed while the board runs: look again for what was missing (disarmed only; a
// device that is still absent NACKs its address at once, one that appears is set up once,
// with the MPU-9250's 100 ms reset wait).
void reprobe_sensors() {
    if (!mpu.present && mpu.init()) {
        say(MAV_SEVERITY_INFO, FSTR("IMU MPU-9250 found"));
        imu_have = false;
    }
    if (mpu.present && !ak.present && ak.init()) {
        say(MAV_SEVERITY_INFO, FSTR("Magnetometer AK8963 found"));
        mag_have = false;
    }
    if ((!ms.present || !ms.crc_ok) && ms.init()) {
        say(MAV_SEVERITY_INFO, FSTR("Depth sensor MS5837-30BA found"));
        baro_have = false;
    }
}

// The relay bank's settings from the parameters, as firmware_sim applies them: RELAY_MODE 0
// synchronous time-proportioning, 1 threshold; the packaged vehicle's switching budget.
void relay_config() {
    bank.cfg.mode = g_param[P_RELAY_MODE] >= 0.5f ? RELAY_THRESHOLD : RELAY_SYNCHRONOUS;
    bank.cfg.dwell_s = g_param[P_RELAY_DWELL_S];
    bank.cfg.on_thr = g_param[P_RELAY_ON_THR];
    bank.cfg.off_thr = g_param[P_RELAY_OFF_THR];
    bank.cfg.cycle_s = g_param[P_RELAY_CYCLE_S];
    // 100 000 rated operations per relay over a 10 h target life (rov_hil.core.wear.RelayBudget
    // of rov_hil/vehicles/amc_rov_iv.toml): 166.7 operations a minute, a 60 s bucket.
    const float per_s = 100000.0f / (10.0f * 3600.0f);
    bank.cfg.budget.enabled = true;
    bank.cfg.budget.wear_priority = true;
    bank.cfg.budget.en_per_s = per_s;
    bank.cfg.budget.rev_per_s = per_s;
    bank.cfg.budget.bucket_s = 60.0f;
}

// --- tasks -----------------------------------------------------------------------------

// The bytes of the frame being parsed: when it fails its CRC (a false start byte inside
// noise, or a frame cut short), parsing starts again at the byte after its start, so a real
// frame swallowed by a false header is still found (as pymavlink resynchronises).
uint8_t fbuf[MAVLINK_MAX_PACKET_LEN];
uint16_t flen;
uint8_t replay[MAVLINK_MAX_PACKET_LEN + 64];  // + the rest of one UART read (see task_rx)
uint16_t rlen, rpos;
bool verified_one;  // a signature was checked (21 ms of SHA-256): end this pass

uint32_t last_rx_ms;

// Replay what followed the false start, ahead of what was still to be replayed.
void resync() {
    uint16_t rest = (uint16_t)(rlen - rpos);
    uint16_t n = flen > 1 ? (uint16_t)(flen - 1) : 0;
    if (n + rest > sizeof(replay)) n = (uint16_t)(sizeof(replay) - rest);
    memmove(replay + n, replay + rpos, rest);
    memcpy(replay, fbuf + 1, n);
    rlen = (uint16_t)(n + rest);
    rpos = 0;
    flen = 0;
    // A bad frame flagged as signed leaves the parser waiting for its signature: start over.
    rxstatus.parse_state = MAVLINK_PARSE_STATE_IDLE;
}

void feed(uint8_t c, uint32_t now) {
    if (rxstatus.parse_state <= MAVLINK_PARSE_STATE_IDLE) {
        if (c != MAVLINK_STX && c != MAVLINK_STX_MAVLINK1) return;
        flen = 0;
    }
    if (flen < sizeof(fbuf)) fbuf[flen++] = c;
    uint8_t r = mavlink_frame_char_buffer(&rxmsg, &rxstatus, c, 0, 0);
    if (r == MAVLINK_FRAMING_INCOMPLETE && rxstatus.parse_state <= MAVLINK_PARSE_STATE_IDLE) {
        // The parser gave up on a header (an incompatibility flag it does not know): a real
        // frame may start among the bytes it took.
        crc_errors++;
        resync();
        return;
    }
    if ((r == MAVLINK_FRAMING_OK || r == MAVLINK_FRAMING_BAD_SIGNATURE) && rxstatus.signing &&
        (rxmsg.incompat_flags & MAVLINK_IFLAG_SIGNED))
        verified_one = true;
    if (r == MAVLINK_FRAMING_OK) {
        flen = 0;
        rx_frames++;
        handle(rxmsg, now);
    } else if (r == MAVLINK_FRAMING_BAD_SIGNATURE) {
        flen = 0;
        note_reject(rxmsg);
    } else if (r == MAVLINK_FRAMING_BAD_CRC) {
        if (mav_msg_entry(rxmsg.msgid)) crc_errors++;
        else unknown_ids++;
        resync();
    }
}

bool task_rx(uint32_t now_us) {
    uint32_t now = hal::millis();
    bool worked = false;
    verified_one = false;
    // Everything the RX ring holds, in 64-byte reads (a loop pass can take a few ms: one read
    // a pass would fall behind a full line and let the ring overflow).
    for (uint8_t pass = 0; pass < 8 && !verified_one; pass++) {
        uint8_t buf[64];
        // Bytes deferred after a signature check are parsed first; new ones only while they fit.
        uint16_t n = sizeof(replay) - (rlen - rpos) >= sizeof(buf) ? hal::uart_read(buf, sizeof(buf)) : 0;
        if (n) last_rx_ms = now;
        if (!n && rpos == rlen) {
            if (pass > 0) break;
            // A frame cut short (or a false header in noise) would wait for bytes that never
            // come and swallow the next real frame: after 20 ms of silence, start over.
            if (rxstatus.parse_state <= MAVLINK_PARSE_STATE_IDLE || now - last_rx_ms < 20) return false;
            truncated++;
            resync();
        }
        worked = true;
        uint16_t i = 0;
        while ((rpos < rlen || i < n) && !verified_one) {
            if (rpos < rlen) feed(replay[rpos++], now);
            else feed(buf[i++], now);
        }
        // After a signature check, the rest waits for the next pass of the loop: one SHA-256
        // per pass keeps the 5 ms control tick from waiting for several (the ring holds 44 ms).
        uint16_t rest = (uint16_t)(rlen - rpos);
        memmove(replay, replay + rpos, rest);
        uint16_t more = (uint16_t)(n - i);
        if (rest + more > sizeof(replay)) more = (uint16_t)(sizeof(replay) - rest);  // cannot happen: 280 + 64
        memcpy(replay + rest, buf + i, more);
        rlen = (uint16_t)(rest + more);
        rpos = 0;
        if (!n) break;
    }
    return worked;
}

bool task_control(uint32_t now_us) {
    uint32_t now = hal::millis();
    FsConfig cfg = {g_param[P_FS_GCS_ENABLE] >= 0.5f, g_param[P_FS_GCS_TIMEOUT], g_param[P_FS_PILOT_INPUT] >= 0.5f,
                    g_param[P_FS_PILOT_TIMEOUT]};
    FsEvent ev[2];
    handle_events(ev, fs.check(now, armed, mode == MODE_MANUAL, cfg, ev));
    relay_config();
    if (armed) {
        float d[3] = {0, 0, 0};
        if (mode == MODE_MANUAL) {
            manual_demands(pilot, d);
        } else {
            AutopilotGains g = {g_param[P_DEPTH_KP], g_param[P_DEPTH_KI], g_param[P_DEPTH_KD], g_param[P_DEPTH_BAND_M],
                                g_param[P_DEPTH_DEADZONE], g_param[P_HDG_KP], g_param[P_HDG_KI], g_param[P_HDG_KD],
                                g_param[P_HDG_BAND_RAD], g_param[P_HDG_DEADZONE], g_param[P_SURFACE_DEPTH_M],
                                g_param[P_STEER_TIMED], g_param[P_STEER_BAND_RAD], g_param[P_STEER_LEAD_S],
                                g_param[P_STEER_GAP_S], g_param[P_STEER_SURGE_CYC], g_param[P_STEER_TURN_RAD],
                                g_param[P_PIVOT_TURN_RAD]};
            // The laws run once per attitude sample (50 Hz, as firmware_sim's autopilot and
            // hil sim), in phase with the samples whenever a mode starts; between samples the
            // demands hold (recomputing them at 200 Hz from the same measurements only adds
            // relay operations). Without samples (HIL bridge gone) they still run every 50 ms.
            if (ctl_valid && ctl_mode == mode && ctl_samples == ahrs_samples && now - ctl_ms < 50) {
                d[0] = ctl_demands[0];
                d[1] = ctl_demands[1];
                d[2] = ctl_demands[2];
            } else {
                autopilot.set_gains(g);
                Nav nav = {dnav.depth_m, dnav.rate_m_s, ahrs.yaw, ahrs.rates.z};
                autopilot.update(mode, now, nav, pilot, d);
                ctl_valid = true;
                ctl_mode = mode;
                ctl_ms = now;
                ctl_samples = ahrs_samples;
                for (uint8_t i = 0; i < 3; i++) ctl_demands[i] = d[i];
            }
        }
        bank.command(now, d);
    } else {
        bank.force_off(now);
    }
    apply_outputs(now);
    return true;
}

bool task_imu(uint32_t now_us) {
    if (hil_active || !mpu.present) return false;
    if (!mpu.read()) return true;
    uint32_t now = hal::millis();
    float dt = imu_have ? clampf((now - imu_ms) * 0.001f, 0.0f, 0.1f) : 0.0f;
    Vec3 mag = ak.mag_gauss;
    mag.x -= g_param[P_COMPASS_OFS_X] * 0.001f;
    mag.y -= g_param[P_COMPASS_OFS_Y] * 0.001f;
    mag.z -= g_param[P_COMPASS_OFS_Z] * 0.001f;
    ahrs.tau_s = g_param[P_AHRS_TAU_S];
    ahrs.declination_rad = g_param[P_AHRS_DECL_DEG] * (PI_F / 180.0f);
    ahrs.update(dt, mpu.acc_m_s2, mpu.gyro_rad_s, mag, fresh(mag_have, mag_ms, now));
    ahrs_samples++;
    imu_ms = now;
    imu_have = true;
    return true;
}

bool task_mag(uint32_t now_us) {
    if (hil_active || !ak.present) return false;
    if (ak.read()) {
        mag_ms = hal::millis();
        mag_have = true;
    }
    return true;
}

bool task_baro(uint32_t now_us) {
    if (hil_active || !ms.present || !ms.crc_ok) return false;
    if (ms.state != 0 && now_us - ms.t_cmd_us < 10000u) return false;
    if (ms.task(now_us)) {
        uint32_t now = hal::millis();
        baro_hPa = ms.press_hPa;
        baro_temp_c = ms.temp_c;
        baro_ms = now;
        baro_have = true;
        dnav.update(now, depth_from_pressure_m(baro_hPa));
        note_home(dnav.depth_m);
    }
    return true;
}

bool task_adc(uint32_t now_us) {
    if (adc_busy) {
        if (!hal::adc_ready()) return false;
        float v = hal::adc_value() / 1024.0f * g_param[P_BATT_VREF_V] * g_param[P_BATT_DIV_RATIO];
        // 1 s low-pass at 10 Hz samples.
        batt_V = batt_have ? batt_V + 0.1f * (v - batt_V) : v;
        batt_have = true;
        adc_busy = false;
        return true;
    }
    hal::adc_start(0);
    adc_busy = true;
    return true;
}

bool due(uint32_t &next, uint32_t period, uint32_t now) {
    if ((int32_t)(now - next) < 0) return false;
    next += period;
    if ((int32_t)(now - next) >= 0) next = now + period;  // skip missed slots instead of bursting
    return true;
}

void telemetry_one(uint16_t payload, uint32_t now, void (*send)(uint32_t)) {
    win_due++;
    if (room(payload, true)) {
        send(now);
    } else {
        win_skipped++;
        tx_skipped++;
    }
}

void tx_att(uint32_t now) { send_attitude(now); }
void tx_imu(uint32_t now) { send_scaled_imu(now); }
void tx_press(uint32_t now) { send_pressure(now); }
void tx_servo(uint32_t now) { send_servo(hal::micros()); }
void tx_vfr(uint32_t now) { send_vfr_hud(); }

bool task_telemetry(uint32_t now_us) {
    uint32_t now = hal::millis();
    if (due(next_hb_ms, 1000, now)) push_reply(R_HEARTBEAT);
    if (due(next_sys_ms, 1000, now)) push_reply(R_SYS_STATUS);
    if (due(next_att_ms, 20, now) && attitude_fresh(now)) telemetry_one(MAVLINK_MSG_ID_ATTITUDE_LEN, now, tx_att);
    if (due(next_imu_ms, 20, now) && attitude_fresh(now)) telemetry_one(MAVLINK_MSG_ID_SCALED_IMU_LEN, now, tx_imu);
    if (due(next_press_ms, 100, now) && pressure_fresh(now))
        telemetry_one(MAVLINK_MSG_ID_SCALED_PRESSURE2_LEN, now, tx_press);
    // A change report waiting in the queue stands for the periodic one (never after it).
    if (due(next_servo_ms, 20, now) && !reply_pending(R_SERVO))
        telemetry_one(MAVLINK_MSG_ID_SERVO_OUTPUT_RAW_LEN, now, tx_servo);
    if (due(next_vfr_ms, 200, now)) telemetry_one(MAVLINK_MSG_ID_VFR_HUD_LEN, now, tx_vfr);
    if ((int32_t)(now - win_end_ms) >= 0) {
        drop_rate_comm = win_due ? (uint16_t)((10000ul * win_skipped) / win_due) : 0;
        win_due = win_skipped = 0;
        win_end_ms = now + 1000;
    }
    return true;
}

bool task_output(uint32_t now_us) {
    bool worked = false;
    uint32_t now = hal::millis();
    while (r_count) {
        Reply &r = replies[r_head];
        if (!room(payload_len(r), false)) break;
        switch (r.kind) {
        case R_TEXT: {
            Text &t = texts[t_head];
            mavlink_msg_statustext_send(MAVLINK_COMM_0, t.sev, t.s, 0, 0);
            t_head = (uint8_t)((t_head + 1) % N_TEXTS);
            t_count--;
            break;
        }
        case R_ACK: mavlink_msg_command_ack_send(MAVLINK_COMM_0, r.a, r.b, 0, 0, 0, 0); break;
        case R_PARAM: send_param(r.a); break;
        case R_HEARTBEAT: send_heartbeat(); break;
        case R_SYS_STATUS: send_sys_status(); break;
        case R_SERVO: send_servo_values(r.t, unpack_servo(r.b, 0), unpack_servo(r.b, 1), unpack_servo(r.b, 2)); break;
        case R_AUTOPILOT_VERSION: send_autopilot_version(); break;
        case R_MSG: send_plan_message(r.a, now); break;
        case R_HOME: send_home(); break;
        case R_MISSION_COUNT:  // an empty list of every type: the board keeps no mission
            mavlink_msg_mission_count_send(MAVLINK_COMM_0, (uint8_t)(r.a >> 8), (uint8_t)r.a, 0, r.b);
            break;
        case R_MISSION_ACK:
            mavlink_msg_mission_ack_send(MAVLINK_COMM_0, (uint8_t)(r.a >> 8), (uint8_t)r.a, (uint8_t)r.t, r.b);
            break;
        }
        r_head = (uint8_t)((r_head + 1) % N_REPLIES);
        r_count--;
        worked = true;
    }
    // The parameter stream fills the line's spare room and never crowds telemetry out.
    if (param_stream >= 0 && r_count == 0 &&
        hal::uart_tx_free() >= hal::uart_tx_size() * 3 / 4 + MAVLINK_MSG_ID_PARAM_VALUE_LEN + FRAME_OVERHEAD) {
        send_param((uint16_t)param_stream);
        param_stream = (int16_t)(param_stream + 1 >= P_COUNT ? -1 : param_stream + 1);
        worked = true;
    }
    return worked;
}

bool task_storage(uint32_t now_us) { return storage_task(); }

bool task_housekeeping(uint32_t now_us) {
    uint32_t now = hal::millis();
    if (signing_on) signing.timestamp += 10000;  // 100 ms in 10 us units: the clock moves on
    if (hil_active && !fresh(hil_have, hil_ms, now)) {
        hil_active = false;
        if (mpu.present || (ms.present && ms.crc_ok)) say(MAV_SEVERITY_NOTICE, FSTR("HIL_SENSOR lost: bus sensors"));
        else say(MAV_SEVERITY_NOTICE, FSTR("HIL_SENSOR lost: no sensors"));
    }
    if (now - last_counter_save_ms >= COUNTER_SAVE_MS) save_counters(now);
    announce_rejects(now);
    if ((int32_t)(now - next_sensor_text_ms) >= 0) {
        next_sensor_text_ms = now + SENSOR_TEXT_MS;
        if (!armed && !hil_active && (sensors_missing() || !ak.present)) {
            reprobe_sensors();
            say_missing_sensors();
        }
    }
    if ((int32_t)(now - next_loop_text_ms) >= 0) {
        next_loop_text_ms = now + LOOP_TEXT_MS;
        say(MAV_SEVERITY_INFO, FSTR("Loop max %lu us idle %.0f%% stack free %u B"),
            (unsigned long)sched.stats.last_loop_max_us, (double)sched.stats.last_idle_pct, (unsigned)hal::stack_free());
        // Which task made the worst loop: each task's longest run since the last report [us].
        Task *t = sched.tasks;
        say(MAV_SEVERITY_INFO, FSTR("Tmax us rx %lu ctl %lu imu %lu mag %lu baro %lu"), (unsigned long)t[0].max_us,
            (unsigned long)t[1].max_us, (unsigned long)t[2].max_us, (unsigned long)t[3].max_us,
            (unsigned long)t[4].max_us);
        say(MAV_SEVERITY_INFO, FSTR("Tmax us adc %lu tel %lu out %lu ee %lu hk %lu"), (unsigned long)t[5].max_us,
            (unsigned long)t[6].max_us, (unsigned long)t[7].max_us, (unsigned long)t[8].max_us,
            (unsigned long)t[9].max_us);
        for (uint8_t i = 0; i < sched.n; i++) t[i].max_us = 0;
    }
    // Status LED (INTERFACE.md): 20 phases of 100 ms.
    led_phase = (uint8_t)((led_phase + 1) % 20);
    bool on;
    if (fs.active()) on = led_phase & 1;
    else if (armed) on = true;
    else if (!hil_active && sensors_missing()) on = led_phase == 0 || led_phase == 2;
    else if (hil_active) on = (led_phase % 10) != 9;
    else on = (led_phase % 10) < 5;
    hal::led(on);
    return true;
}

Task TASKS[] = {
    {task_rx, 0, 0, 0, 0, 0},
    {task_control, 5000, 0, 0, 0, 0},
    {task_imu, 20000, 0, 0, 0, 0},  // 50 Hz: the rate of ATTITUDE, DLPF 20 Hz
    {task_mag, 20000, 0, 0, 0, 0},
    {task_baro, 5000, 0, 0, 0, 0},
    {task_adc, 50000, 0, 0, 0, 0},
    {task_telemetry, 5000, 0, 0, 0, 0},
    {task_output, 0, 0, 0, 0, 0},
    {task_storage, 0, 0, 0, 0, 0},
    {task_housekeeping, 100000, 0, 0, 0, 0},
};

const char *reset_words_P(uint8_t c) {
    if (c & 8) return FSTR("watchdog");
    if (c & 4) return FSTR("brown-out");
    if (c & 2) return FSTR("external");
    if (c & 1) return FSTR("power-on");
    return FSTR("unknown");
}

}  // namespace

// --- the parameter table's board figures ------------------------------------------------

float param_dynamic(uint8_t id) {
    if (id >= P_RLY_OPS_P_EN && id <= P_RLY_OPS_V_REV) return (float)contacts.ops[id - P_RLY_OPS_P_EN];
    switch (id) {
    case P_LOOP_MAX_US: return (float)(sched.stats.have_window ? sched.stats.last_loop_max_us : sched.stats.loop_max_us);
    case P_LOOP_IDLE_PCT: {
        if (sched.stats.have_window) return sched.stats.last_idle_pct;
        // Before the first 10 s window: the share so far.
        uint32_t elapsed = hal::micros() - sched.stats.window_start_us;
        float busy = elapsed ? (float)sched.stats.busy_us / (float)elapsed : 0.0f;
        return busy >= 1.0f ? 0.0f : 100.0f * (1.0f - busy);
    }
    case P_STACK_FREE_B: return (float)hal::stack_free();
    case P_RESET_CAUSE: return (float)reset_cause;
    default: return 0.0f;
    }
}


// --- boot and loop -------------------------------------------------------------------------

void app_setup() {
    hal::init();
    reset_cause = hal::reset_cause();
    uint32_t now = hal::millis();
    contacts.reset(hal::micros());
    hal::relays_write(0);
    uint8_t params_state = params_load();
    relay_config();
    bank.reset();  // after its settings: the budget's buckets start full
    // The vertical thruster keeps a short sigma-delta (rov_hil.model.simulator.vertical_relays:
    // 4 x the packaged vehicle's 50 ms dwell); the main pair shares the synchronous cycle.
    bank.set_channel(2, RELAY_PROPORTIONAL, 0.2f);
    load_counters();
    load_signing();
    ahrs.reset();
    ahrs.tau_s = g_param[P_AHRS_TAU_S];
    ahrs.declination_rad = g_param[P_AHRS_DECL_DEG] * (PI_F / 180.0f);
    dnav.reset();
    autopilot.reset();
    fs.reset();
    // The sensors: each probe is bounded (a missing device NACKs, a stuck bus times out).
    mpu.init();
    if (mpu.present) ak.init();  // the AK8963 is reachable only through the MPU's bypass
    ms.init();

    char words[12];
    const char *w = reset_words_P(reset_cause);
    uint8_t k = 0;
    for (; k + 1u < sizeof(words) && pgm_u8(w + k); k++) words[k] = (char)pgm_u8(w + k);
    words[k] = 0;
    say(MAV_SEVERITY_INFO, FSTR("ROV board 1.0 ready, reset: %s"), words);
    if (reset_cause & 8) say(MAV_SEVERITY_CRITICAL, FSTR("Watchdog reset: the loop hung, relays were dropped"));
    if (params_state) say(MAV_SEVERITY_NOTICE, FSTR("Params: EEPROM blank or bad, defaults loaded"));
    else say(MAV_SEVERITY_INFO, FSTR("Params loaded from EEPROM"));
    if (mpu.present) say(MAV_SEVERITY_INFO, FSTR("IMU MPU-9250 found"));
    if (ak.present) say(MAV_SEVERITY_INFO, FSTR("Magnetometer AK8963 found"));
    if (ms.present && ms.crc_ok) say(MAV_SEVERITY_INFO, FSTR("Depth sensor MS5837-30BA found"));
    say_missing_sensors();

    now = hal::millis();
    next_att_ms = next_imu_ms = next_press_ms = next_servo_ms = next_hb_ms = next_sys_ms = next_vfr_ms = now;
    win_end_ms = now + 1000;
    next_sensor_text_ms = now + SENSOR_TEXT_MS;
    next_loop_text_ms = now + LOOP_TEXT_MS;
    last_counter_save_ms = now;
    sched.init(TASKS, sizeof(TASKS) / sizeof(TASKS[0]), hal::micros(), 10000000ul);
    hal::wdt_start();
}

void app_loop_once() {
    hal::wdt_kick();
    // Nothing worked this pass: sleep to the next interrupt (the time asleep is idle time, as
    // the spinning was; simavr skips it, and a real board draws less).
    if (!sched.run_once()) hal::idle();
}

void app_view(AppView *v) {
    uint32_t now = hal::millis();
    v->armed = armed;
    v->mode = mode;
    v->failsafe = fs.active();
    v->hil = hil_active;
    v->imu_present = mpu.present;
    v->mag_present = ak.present;
    v->baro_present = ms.present && ms.crc_ok;
    v->porta = contacts.porta();
    for (uint8_t i = 0; i < 3; i++) v->levels[i] = bank.level(i);
    v->roll = ahrs.roll;
    v->pitch = ahrs.pitch;
    v->yaw = ahrs.yaw;
    v->depth_m = dnav.depth_m;
    v->battery_V = batt_V;
    v->rx_frames = rx_frames;
    v->crc_errors = crc_errors;
    v->unknown_ids = unknown_ids;
    v->sign_rejects = sign_rejects;
    v->tx_skipped = tx_skipped;
    v->replies_dropped = replies_dropped;
    v->loop_max_us = sched.stats.last_loop_max_us;
    v->idle_pct = sched.stats.last_idle_pct;
    for (uint8_t i = 0; i < N_RELAY_PINS; i++) v->relay_ops[i] = contacts.ops[i];
    v->counter_saves = counter_saves;
    (void)now;
}
