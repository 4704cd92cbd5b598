// The generated message table (MAVLINK_MESSAGE_CRCS) in flash, found by bisection.
#include "mav.h"
#include "pgm.h"

static const mavlink_msg_entry_t TABLE[] PROGMEM = MAVLINK_MESSAGE_CRCS;

const mavlink_msg_entry_t *mav_msg_entry(uint32_t msgid) {
    static mavlink_msg_entry_t found;  // the library reads the entry right away
    uint16_t lo = 0, hi = sizeof(TABLE) / sizeof(TABLE[0]) - 1;
    while (lo <= hi) {
        uint16_t mid = (uint16_t)((lo + hi) / 2);
        uint32_t id = pgm_u32(&TABLE[mid].msgid);
        if (id == msgid) {
            pgm_memcpy(&found, &TABLE[mid], sizeof(found));
            return &found;
        }
        if (id < msgid) lo = (uint16_t)(mid + 1);
        else if (mid == 0) break;
        else hi = (uint16_t)(mid - 1);
    }
    return 0;
}
