// The link's receiving side: the byte parser with its resynchronisation, and the figures
// SYS_STATUS and the host tests read. What each message does is gcs.cpp's.
#pragma once
#include <stdint.h>

#include "mav.h"

enum { VEHICLE_SYSTEM = 1, VEHICLE_COMPONENT = 1 };

struct LinkCounters {
    uint32_t rx_frames;    // frames that passed the CRC (and the signature)
    uint32_t crc_errors;   // known messages with a bad CRC, headers the parser gave up on
    uint32_t unknown_ids;  // frames of messages this firmware does not know
    uint32_t sign_rejects;
    uint32_t truncated;    // frames cut short (20 ms of silence mid-frame)
};
extern LinkCounters link_counters;

// The parser's status: signing.cpp hangs the key and the streams on it.
mavlink_status_t &link_rx_status();

// Addressed to this vehicle: its own ids, or 0 (broadcast).
bool for_us(uint8_t system, uint8_t component);

bool task_rx(uint32_t now_us);
