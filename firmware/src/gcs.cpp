#include "gcs.h"

#include "commands.h"
#include "flight.h"
#include "gcs_params.h"
#include "link.h"
#include "mission.h"
#include "outbox.h"
#include "pgm.h"
#include "signing.h"
#include "sources.h"
#include "util.h"

namespace {

uint16_t sender(const mavlink_message_t &m) { return (uint16_t)(m.sysid << 8 | m.compid); }

void manual_control(const mavlink_manual_control_t &mc, uint32_t now) {
    if (mc.target != 0 && mc.target != VEHICLE_SYSTEM) return;
    Pilot &p = vehicle.pilot;
    p.x = (int16_t)clampf(mc.x, -1000, 1000);
    p.y = (int16_t)clampf(mc.y, -1000, 1000);
    p.z = (int16_t)clampf(mc.z, 0, 1000);
    p.r = (int16_t)clampf(mc.r, -1000, 1000);
    FsEvent ev[2];
    flight_events(ev, flight.fs.pilot_input(now, ev));
}

// MAVLink FTP: the board has no file system, so every request is refused at once and the
// ground station (MAVProxy's and QGroundControl's parameter download for ArduPilot) falls
// back to PARAM_REQUEST_LIST instead of waiting out its timeout. Replies (ACK, NAK) are not answered.
void ftp_msg(const mavlink_message_t &m) {
    mavlink_file_transfer_protocol_t f;
    mavlink_msg_file_transfer_protocol_decode(&m, &f);
    if (!for_us(f.target_system, f.target_component) || f.payload[3] >= 128) return;
    uint16_t seq = (uint16_t)(f.payload[0] | f.payload[1] << 8);
    push_reply(R_FTP_NAK, sender(m), f.payload[3], (uint32_t)(uint16_t)(seq + 1) | (uint32_t)f.payload[2] << 16);
}

}  // namespace

void gcs_handle(const mavlink_message_t &m, uint32_t now) {
    if (m.sysid == VEHICLE_SYSTEM && m.compid == VEHICLE_COMPONENT) return;  // our own echo
    switch (m.msgid) {
    case MAVLINK_MSG_ID_HEARTBEAT:
        if (mavlink_msg_heartbeat_get_type(&m) == MAV_TYPE_GCS) {
            FsEvent ev[2];
            flight_events(ev, flight.fs.gcs_heartbeat(now, ev));
        }
        break;
    case MAVLINK_MSG_ID_MANUAL_CONTROL: {
        mavlink_manual_control_t mc;
        mavlink_msg_manual_control_decode(&m, &mc);
        manual_control(mc, now);
        break;
    }
    case MAVLINK_MSG_ID_COMMAND_LONG: {
        mavlink_command_long_t c;
        mavlink_msg_command_long_decode(&m, &c);
        if (for_us(c.target_system, c.target_component)) command_long(c, sender(m), now);
        break;
    }
    case MAVLINK_MSG_ID_COMMAND_INT: {  // as the COMMAND_LONG it stands for: x, y, z in params 5-7
        mavlink_command_int_t ci;
        mavlink_msg_command_int_decode(&m, &ci);
        mavlink_command_long_t c = {ci.param1, ci.param2, ci.param3, ci.param4, (float)ci.x, (float)ci.y, ci.z,
                                    ci.command, ci.target_system, ci.target_component, 0};
        if (for_us(c.target_system, c.target_component)) command_long(c, sender(m), now);
        break;
    }
    case MAVLINK_MSG_ID_SET_MODE: {  // no acknowledgement: a refusal is said in words
        mavlink_set_mode_t s;
        mavlink_msg_set_mode_decode(&m, &s);
        if (s.target_system == 0 || s.target_system == VEHICLE_SYSTEM)
            mode_request((float)s.base_mode, (float)s.custom_mode, 0.0f, false);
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
        if (for_us(p.target_system, p.target_component)) param_stream_start();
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
    case MAVLINK_MSG_ID_MISSION_COUNT: {
        mavlink_mission_count_t c;
        mavlink_msg_mission_count_decode(&m, &c);
        if (for_us(c.target_system, c.target_component)) mission_count_msg(sender(m), c, now);
        break;
    }
    case MAVLINK_MSG_ID_MISSION_ITEM_INT: {
        mavlink_mission_item_int_t it;
        mavlink_msg_mission_item_int_decode(&m, &it);
        if (for_us(it.target_system, it.target_component)) mission_item_msg(sender(m), it, now);
        break;
    }
    case MAVLINK_MSG_ID_MISSION_REQUEST_LIST: {
        mavlink_mission_request_list_t r;
        mavlink_msg_mission_request_list_decode(&m, &r);
        if (for_us(r.target_system, r.target_component)) mission_request_list_msg(sender(m), r.mission_type);
        break;
    }
    case MAVLINK_MSG_ID_MISSION_REQUEST_INT: {
        mavlink_mission_request_int_t r;
        mavlink_msg_mission_request_int_decode(&m, &r);
        if (for_us(r.target_system, r.target_component)) mission_request_int_msg(sender(m), r.seq, r.mission_type);
        break;
    }
    case MAVLINK_MSG_ID_MISSION_REQUEST: {  // the deprecated float form: to MISSION_REQUEST_INT, please
        mavlink_mission_request_t r;
        mavlink_msg_mission_request_decode(&m, &r);
        if (for_us(r.target_system, r.target_component))
            push_reply(R_MISSION_ACK, sender(m), r.mission_type, MAV_MISSION_UNSUPPORTED);
        break;
    }
    case MAVLINK_MSG_ID_MISSION_CLEAR_ALL: {
        mavlink_mission_clear_all_t c;
        mavlink_msg_mission_clear_all_decode(&m, &c);
        if (for_us(c.target_system, c.target_component)) mission_clear_msg(sender(m), c.mission_type);
        break;
    }
    case MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL:
        ftp_msg(m);
        break;
    case MAVLINK_MSG_ID_SETUP_SIGNING: {
        mavlink_setup_signing_t s;
        mavlink_msg_setup_signing_decode(&m, &s);
        signing_setup_msg(s);
        break;
    }
    default:
        break;
    }
}
