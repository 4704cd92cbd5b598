// The generated library in this firmware: its helpers' one copy, the message table
// (MAVLINK_MESSAGE_CRCS) in flash, found by bisection, and the one channel status every
// sender shares.
#include "mav.h"
#include "pgm.h"

#if defined(__GNUC__) && !defined(__clang__) && __GNUC__ >= 9
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Waddress-of-packed-member"
#endif
#include "mavlink_helpers.h"
#if defined(__GNUC__) && !defined(__clang__) && __GNUC__ >= 9
#pragma GCC diagnostic pop
#endif

static const mavlink_msg_entry_t TABLE[] PROGMEM = MAVLINK_MESSAGE_CRCS;

static mavlink_status_t channel_status[MAVLINK_COMM_NUM_BUFFERS];

mavlink_status_t *mavlink_get_channel_status(uint8_t chan) { return &channel_status[chan]; }

const mavlink_msg_entry_t *mavlink_get_msg_entry(uint32_t msgid) {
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
