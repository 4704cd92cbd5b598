// The generated MAVLink C library (pymavlink's mavgen, build/mavlink), configured for one
// channel, a few signing streams, and a message table in flash. Include only from the one
// translation unit that owns the link (link.cpp): the library's state is per translation
// unit (static inline helpers).
#pragma once
#include <stdint.h>
#define MAVLINK_COMM_NUM_BUFFERS 1
#define MAVLINK_MAX_SIGNING_STREAMS 4
#define MAVLINK_USE_CONVENIENCE_FUNCTIONS
#define MAVLINK_GET_MSG_ENTRY
#include "sha256.h"  // the library's HAVE_MAVLINK_SHA256 hook: SHA-256 fit for the AVR
#include "mavlink_types.h"

extern mavlink_system_t mavlink_system;
void mav_send_bytes(mavlink_channel_t chan, const uint8_t *buf, uint16_t len);
#define MAVLINK_SEND_UART_BYTES(chan, buf, len) mav_send_bytes(chan, buf, len)

// The library looks every message up (CRC extra, lengths); the table lives in flash
// (mav_table.cpp) instead of 2.5 KB of RAM.
const mavlink_msg_entry_t *mav_msg_entry(uint32_t msgid);
static inline const mavlink_msg_entry_t *mavlink_get_msg_entry(uint32_t msgid) { return mav_msg_entry(msgid); }

#if defined(__GNUC__) && !defined(__clang__) && __GNUC__ >= 9
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Waddress-of-packed-member"
#pragma GCC diagnostic ignored "-Wpedantic"
#endif
#include "common/mavlink.h"
#if defined(__GNUC__) && !defined(__clang__) && __GNUC__ >= 9
#pragma GCC diagnostic pop
#endif
