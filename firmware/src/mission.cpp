#include "mission.h"

#include <math.h>

#include "outbox.h"
#include "pgm.h"
#include "text.h"
#include "util.h"

namespace {

enum { REQUEST_TIMEOUT_MS = 1000, REQUEST_TRIES = 5, MISSION_TYPE_ALL = 255 };
const float LOCAL_XY_SCALE = 1e4f;  // MISSION_ITEM_INT's local x, y: metres x 1e4
const float MAX_SPEED_M_S = 2.0f;

struct Upload {
    bool active;
    uint16_t station;
    uint8_t count, got, tries;
    uint32_t asked_ms;
};

struct Missions {
    MissionItem table[2][MISSION_CAPACITY];  // the kept mission and the one arriving
    uint8_t kept;                            // which table is the kept mission
    uint8_t count;                           // its items
    Upload up;
};
Missions ms;

void ack(uint16_t station, uint8_t mission_type, uint8_t result) {
    push_reply(R_MISSION_ACK, station, mission_type, result);
}

void ask(uint32_t now) {
    ms.up.asked_ms = now;
    ms.up.tries++;
    push_reply(R_MISSION_REQUEST, ms.up.station, MAV_MISSION_TYPE_MISSION, ms.up.got);
}

// What the vehicle can fly (rov_hil.link.mission_protocol.mission_from_items): false with the
// reason said when it cannot; its waypoints and length [m] when it can.
bool check(const MissionItem *items, uint8_t n, uint8_t &waypoints, float &length_m) {
    waypoints = 0;
    length_m = 0;
    float last_n = 0, last_e = 0;
    char w[20];
    for (uint8_t i = 0; i < n; i++) {
        const MissionItem &it = items[i];
        if (it.command == MAV_CMD_DO_CHANGE_SPEED) {
            if (!(it.param[1] > 0 && it.param[1] <= MAX_SPEED_M_S)) {
                say(MAV_SEVERITY_WARNING, FSTR("Mission refused: item %u: speed %g m/s out of range"), (unsigned)i,
                    (double)it.param[1]);
                return false;
            }
        } else if (it.command == MAV_CMD_NAV_WAYPOINT) {
            if (it.frame != MAV_FRAME_LOCAL_NED) {
                say(MAV_SEVERITY_WARNING, FSTR("Mission refused: item %u: only local NED waypoints (frame 1)"),
                    (unsigned)i);
                return false;
            }
            if (!is_finite(it.z) || it.z < 0) {
                float_words(it.z, w, sizeof(w));
                say(MAV_SEVERITY_WARNING, FSTR("Mission refused: item %u: depth %s not a depth"), (unsigned)i, w);
                return false;
            }
            float north = it.x / LOCAL_XY_SCALE, east = it.y / LOCAL_XY_SCALE;
            if (waypoints) length_m += hypotf(north - last_n, east - last_e);
            last_n = north;
            last_e = east;
            waypoints++;
        } else {
            say(MAV_SEVERITY_WARNING, FSTR("Mission refused: item %u: command %u not supported"), (unsigned)i,
                (unsigned)it.command);
            return false;
        }
    }
    if (waypoints < 2) {
        say(MAV_SEVERITY_WARNING, FSTR("Mission refused: a mission needs at least two waypoints"));
        return false;
    }
    return true;
}

}  // namespace

uint16_t mission_count() { return ms.count; }

const MissionItem &mission_item(uint16_t seq) { return ms.table[ms.kept][seq]; }

void mission_count_msg(uint16_t sender, const mavlink_mission_count_t &c, uint32_t now) {
    if (c.mission_type != MAV_MISSION_TYPE_MISSION) {  // no fence or rally points kept
        ack(sender, c.mission_type, MAV_MISSION_UNSUPPORTED);
        return;
    }
    if (ms.up.active && ms.up.station != sender) {
        say(MAV_SEVERITY_WARNING, FSTR("Mission refused: %u/%u is uploading"), (unsigned)(ms.up.station >> 8),
            (unsigned)(ms.up.station & 0xFF));
        ack(sender, MAV_MISSION_TYPE_MISSION, MAV_MISSION_DENIED);
        return;
    }
    if (c.count > MISSION_CAPACITY) {
        ms.up.active = false;
        say(MAV_SEVERITY_WARNING, FSTR("Mission refused: %u items, room for %u"), (unsigned)c.count,
            (unsigned)MISSION_CAPACITY);
        ack(sender, MAV_MISSION_TYPE_MISSION, MAV_MISSION_NO_SPACE);
        return;
    }
    if (c.count == 0) {  // an empty mission: cleared
        ms.up.active = false;
        ms.count = 0;
        ack(sender, MAV_MISSION_TYPE_MISSION, MAV_MISSION_ACCEPTED);
        return;
    }
    ms.up.active = true;
    ms.up.station = sender;
    ms.up.count = (uint8_t)c.count;
    ms.up.got = 0;
    ms.up.tries = 0;
    ask(now);
}

void mission_item_msg(uint16_t sender, const mavlink_mission_item_int_t &m, uint32_t now) {
    Upload &up = ms.up;
    if (!up.active || up.station != sender || m.mission_type != MAV_MISSION_TYPE_MISSION) return;
    if (m.seq != up.got) {  // ask again for the one still missing
        ask(now);
        return;
    }
    MissionItem &it = ms.table[ms.kept ^ 1][up.got];
    it.param[0] = m.param1;
    it.param[1] = m.param2;
    it.param[2] = m.param3;
    it.param[3] = m.param4;
    it.x = m.x;
    it.y = m.y;
    it.z = m.z;
    it.command = m.command;
    it.frame = m.frame;
    it.current = m.current;
    it.autocontinue = m.autocontinue;
    up.got++;
    if (up.got < up.count) {
        up.tries = 0;
        ask(now);
        return;
    }
    up.active = false;
    uint8_t waypoints;
    float length_m;
    if (!check(ms.table[ms.kept ^ 1], up.count, waypoints, length_m)) {  // the reason is said before the NACK
        ack(sender, MAV_MISSION_TYPE_MISSION, MAV_MISSION_INVALID);
        return;
    }
    ms.kept ^= 1;
    ms.count = up.count;
    ack(sender, MAV_MISSION_TYPE_MISSION, MAV_MISSION_ACCEPTED);
    say(MAV_SEVERITY_INFO, FSTR("Mission: %u waypoints, %.0f m"), (unsigned)waypoints, (double)length_m);
}

void mission_request_list_msg(uint16_t sender, uint8_t mission_type) {
    push_reply(R_MISSION_COUNT, sender, mission_type, mission_type == MAV_MISSION_TYPE_MISSION ? ms.count : 0);
}

void mission_request_int_msg(uint16_t sender, uint16_t seq, uint8_t mission_type) {
    if (mission_type == MAV_MISSION_TYPE_MISSION && seq < ms.count) push_reply(R_MISSION_ITEM, sender, 0, seq);
    else ack(sender, mission_type, MAV_MISSION_INVALID_SEQUENCE);
}

void mission_clear_msg(uint16_t sender, uint8_t mission_type) {
    if (mission_type == MAV_MISSION_TYPE_MISSION || mission_type == MISSION_TYPE_ALL) ms.count = 0;
    ack(sender, mission_type, MAV_MISSION_ACCEPTED);
}

void mission_tick(uint32_t now) {
    Upload &up = ms.up;
    if (!up.active || now - up.asked_ms < REQUEST_TIMEOUT_MS) return;
    if (up.tries >= REQUEST_TRIES) {
        up.active = false;
        say(MAV_SEVERITY_WARNING, FSTR("Mission upload abandoned: no item %u"), (unsigned)up.got);
        ack(up.station, MAV_MISSION_TYPE_MISSION, MAV_MISSION_OPERATION_CANCELLED);
        return;
    }
    ask(now);
}
