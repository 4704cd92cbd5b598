#include "outbox.h"

#include "gcs_params.h"
#include "hal.h"
#include "mav.h"
#include "mission.h"
#include "pgm.h"
#include "telemetry.h"

namespace {

enum {
    N_REPLIES = 16, N_TEXTS = 8, FTP_NAK = 129, FTP_ERR_UNKNOWN_COMMAND = 7,
    FRAME_OVERHEAD = MAVLINK_NUM_NON_PAYLOAD_BYTES,  // unsigned MAVLink 2 frame = payload + 12
};

struct Text { uint8_t sev; char s[MAVLINK_MSG_STATUSTEXT_FIELD_TEXT_LEN + 1]; };

struct Outbox {
    Reply replies[N_REPLIES];
    uint8_t head, count;
    Text texts[N_TEXTS];
    uint8_t t_head, t_count;
    uint32_t dropped;
};
Outbox box;

uint8_t system_of(uint32_t station) { return (uint8_t)(station >> 8); }
uint8_t component_of(uint32_t station) { return (uint8_t)station; }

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
    case R_MISSION_REQUEST: return MAVLINK_MSG_ID_MISSION_REQUEST_INT_LEN;
    case R_MISSION_ITEM: return MAVLINK_MSG_ID_MISSION_ITEM_INT_LEN;
    case R_MSG_INTERVAL: return MAVLINK_MSG_ID_MESSAGE_INTERVAL_LEN;
    case R_FTP_NAK: return MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL_LEN;
    default: return MAVLINK_MSG_ID_SYS_STATUS_LEN;  // the largest of the plan's messages
    }
}

void send_reply(const Reply &r, uint32_t now) {
    switch (r.kind) {
    case R_TEXT: {
        Text &t = box.texts[box.t_head];
        mavlink_msg_statustext_send(MAVLINK_COMM_0, t.sev, t.s, 0, 0);
        box.t_head = (uint8_t)((box.t_head + 1) % N_TEXTS);
        box.t_count--;
        break;
    }
    case R_ACK: mavlink_msg_command_ack_send(MAVLINK_COMM_0, r.a, r.b, 0, 0, system_of(r.t), component_of(r.t)); break;
    case R_PARAM: send_param(r.a); break;
    case R_HEARTBEAT: send_heartbeat(); break;
    case R_SYS_STATUS: send_sys_status(); break;
    case R_SERVO: send_servo_values(r.t, unpack_servo(r.b, 0), unpack_servo(r.b, 1), unpack_servo(r.b, 2)); break;
    case R_AUTOPILOT_VERSION: send_autopilot_version(); break;
    case R_MSG: send_plan_message(r.a, now); break;
    case R_HOME: send_home(); break;
    case R_MISSION_COUNT:
        mavlink_msg_mission_count_send(MAVLINK_COMM_0, system_of(r.a), component_of(r.a), (uint16_t)r.t, r.b);
        break;
    case R_MISSION_ACK:
        mavlink_msg_mission_ack_send(MAVLINK_COMM_0, system_of(r.a), component_of(r.a), (uint8_t)r.t, r.b);
        break;
    case R_MISSION_REQUEST:
        mavlink_msg_mission_request_int_send(MAVLINK_COMM_0, system_of(r.a), component_of(r.a), (uint16_t)r.t, r.b);
        break;
    case R_MISSION_ITEM: {
        const MissionItem &it = mission_item((uint16_t)r.t);
        mavlink_msg_mission_item_int_send(MAVLINK_COMM_0, system_of(r.a), component_of(r.a), (uint16_t)r.t, it.frame,
                                          it.command, it.current, it.autocontinue, it.param[0], it.param[1],
                                          it.param[2], it.param[3], it.x, it.y, it.z, MAV_MISSION_TYPE_MISSION);
        break;
    }
    case R_MSG_INTERVAL: mavlink_msg_message_interval_send(MAVLINK_COMM_0, r.a, (int32_t)r.t); break;
    case R_FTP_NAK: {
        // MAVLink FTP's NAK (opcode 129, size 1, error UnknownCommand): the board has no file system.
        uint8_t p[MAVLINK_MSG_FILE_TRANSFER_PROTOCOL_FIELD_PAYLOAD_LEN] = {0};
        p[0] = (uint8_t)r.t;
        p[1] = (uint8_t)(r.t >> 8);
        p[2] = (uint8_t)(r.t >> 16);
        p[3] = FTP_NAK;
        p[4] = 1;
        p[5] = r.b;
        p[12] = FTP_ERR_UNKNOWN_COMMAND;
        mavlink_msg_file_transfer_protocol_send(MAVLINK_COMM_0, 0, system_of(r.a), component_of(r.a), p);
        break;
    }
    }
}

}  // namespace

bool push_reply(uint8_t kind, uint16_t a, uint8_t b, uint32_t t) {
    if (box.count == N_REPLIES) {
        box.dropped++;
        return false;
    }
    Reply &r = box.replies[(box.head + box.count) % N_REPLIES];
    r.kind = kind;
    r.a = a;
    r.b = b;
    r.t = t;
    box.count++;
    return true;
}

bool reply_pending(uint8_t kind) {
    for (uint8_t i = 0; i < box.count; i++)
        if (box.replies[(box.head + i) % N_REPLIES].kind == kind) return true;
    return false;
}

void say_raw(uint8_t sev, const char *s) {
    if (box.t_count == N_TEXTS || box.count == N_REPLIES) {
        box.dropped++;
        return;
    }
    Text &t = box.texts[(box.t_head + box.t_count) % N_TEXTS];
    t.sev = sev;
    strncpy(t.s, s, sizeof(t.s) - 1);
    t.s[sizeof(t.s) - 1] = 0;
    box.t_count++;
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

bool task_output(uint32_t now_us) {
    bool worked = false;
    uint32_t now = hal::millis();
    while (box.count) {
        Reply &r = box.replies[box.head];
        if (!room(payload_len(r), false)) break;
        send_reply(r, now);
        box.head = (uint8_t)((box.head + 1) % N_REPLIES);
        box.count--;
        worked = true;
    }
    // The parameter stream fills the line's spare room and never crowds telemetry out.
    if (param_stream_pending() && box.count == 0 &&
        hal::uart_tx_free() >= hal::uart_tx_size() * 3 / 4 + MAVLINK_MSG_ID_PARAM_VALUE_LEN + FRAME_OVERHEAD) {
        param_stream_send_next();
        worked = true;
    }
    return worked;
}

uint32_t replies_dropped() { return box.dropped; }
