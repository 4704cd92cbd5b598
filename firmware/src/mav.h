// The generated MAVLink C library (pymavlink's mavgen, build/mavlink), configured for one
// channel, a few signing streams, and a message table in flash. The firmware builds the
// library's helpers once (MAVLINK_SEPARATE_HELPERS: declarations here, definitions in
// mav_table.cpp) and keeps one channel status, so the frames every file sends number their
// sequence in one series. The host tests' ground station defines MAV_OWN_CHANNEL_STATUS
// before including this: it keeps the library's own static helpers, and its own status
// (tests/harness.h), as a separate station would.
#pragma once
#include <stdint.h>
#define MAVLINK_COMM_NUM_BUFFERS 1
#define MAVLINK_MAX_SIGNING_STREAMS 4
#define MAVLINK_USE_CONVENIENCE_FUNCTIONS
#define MAVLINK_GET_MSG_ENTRY
#ifndef MAV_OWN_CHANNEL_STATUS
#define MAVLINK_SEPARATE_HELPERS
#define MAVLINK_GET_CHANNEL_STATUS
#endif
#include "sha256.h"  // the library's HAVE_MAVLINK_SHA256 hook: SHA-256 fit for the AVR
#include "mavlink_types.h"

extern mavlink_system_t mavlink_system;
void mav_send_bytes(mavlink_channel_t chan, const uint8_t *buf, uint16_t len);
#define MAVLINK_SEND_UART_BYTES(chan, buf, len) mav_send_bytes(chan, buf, len)

extern "C" {
// The library looks every message up (CRC extra, lengths); the table lives in flash
// (mav_table.cpp) instead of 2.5 KB of RAM.
const mavlink_msg_entry_t *mavlink_get_msg_entry(uint32_t msgid);
#ifndef MAV_OWN_CHANNEL_STATUS
mavlink_status_t *mavlink_get_channel_status(uint8_t chan);
// Not among the library's separate declarations; the cycle bench (tests/avr_cycles.cpp) calls it.
bool mavlink_signature_check(mavlink_signing_t *signing, mavlink_signing_streams_t *signing_streams,
                             const mavlink_message_t *msg);
#endif
}

#if defined(__GNUC__) && !defined(__clang__) && __GNUC__ >= 9
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Waddress-of-packed-member"
#pragma GCC diagnostic ignored "-Wpedantic"
#endif
#include "common/mavlink.h"
#if defined(__GNUC__) && !defined(__clang__) && __GNUC__ >= 9
#pragma GCC diagnostic pop
#endif
