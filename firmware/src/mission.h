// The mission microservice on the board, as the emulated firmware does it
// (rov_hil/firmware_sim/missions.py, ROV-LINK.md): the board flies no mission (it has no
// position source) but keeps, returns and clears what it is given, exactly.
//
// Upload: MISSION_COUNT starts a transfer with its sender; each item is asked for with
// MISSION_REQUEST_INT, again after 1 s, five times in all; another station is DENIED
// meanwhile. The items arrive in the second of two fixed tables, which becomes the kept
// mission only when the last item is in and the mission checks out (local NED waypoints and
// speed items, at least two waypoints); otherwise the old mission stays and a STATUSTEXT
// says why before the NACK. Downloads and acknowledgements go to whoever asked.
#pragma once
#include <stdint.h>

#include "mav.h"

enum { MISSION_CAPACITY = 16 };

// MISSION_ITEM_INT without its addressing: every field a download gives back.
struct MissionItem {
    float param[4];
    int32_t x, y;
    float z;
    uint16_t command;
    uint8_t frame, current, autocontinue;
};

uint16_t mission_count();
const MissionItem &mission_item(uint16_t seq);  // seq < mission_count()

// The handlers of the microservice's messages; sender = system << 8 | component.
void mission_count_msg(uint16_t sender, const mavlink_mission_count_t &c, uint32_t now_ms);
void mission_item_msg(uint16_t sender, const mavlink_mission_item_int_t &it, uint32_t now_ms);
void mission_request_list_msg(uint16_t sender, uint8_t mission_type);
void mission_request_int_msg(uint16_t sender, uint16_t seq, uint8_t mission_type);
void mission_clear_msg(uint16_t sender, uint8_t mission_type);
void mission_tick(uint32_t now_ms);  // housekeeping: ask again, or give an upload up
