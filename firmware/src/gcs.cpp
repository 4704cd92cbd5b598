#include "gcs.h"

#include "commands.h"
#include "flight.h"
#include "gcs_params.h"
#include "link.h"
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
    case MAVLINK_MSG_ID_MISSION_REQUEST_LIST: {
        mavlink_mission_request_list_t r;
        mavlink_msg_mission_request_list_decode(&m, &r);
        if (for_us(r.target_system, r.target_component)) push_reply(R_MISSION_COUNT, sender(m), r.mission_type);
        break;
    }
    case MAVLINK_MSG_ID_MISSION_COUNT: {  // an upload: the board flies no missions
        mavlink_mission_count_t c;
        mavlink_msg_mission_count_decode(&m, &c);
        if (for_us(c.target_system, c.target_component)) {
            say(MAV_SEVERITY_WARNING, FSTR("Mission refused: no position source"));
            push_reply(R_MISSION_ACK, sender(m), c.mission_type, MAV_MISSION_DENIED);
        }
        break;
    }
    case MAVLINK_MSG_ID_MISSION_CLEAR_ALL: {
        mavlink_mission_clear_all_t c;
        mavlink_msg_mission_clear_all_decode(&m, &c);
        if (for_us(c.target_system, c.target_component)) push_reply(R_MISSION_ACK, sender(m), c.mission_type, MAV_MISSION_ACCEPTED);
        break;
    }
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
