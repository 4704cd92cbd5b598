// What the board keeps in EEPROM besides its parameters, each record with a CRC-16/CCITT-FALSE
// (init 0xFFFF) over its bytes, written behind through storage.h:
// - the signing record at 0x200: 0x53 0x4B, key[32], timestamp u64, CRC (44 bytes, packed,
//   little-endian);
// - the relay operation counters in 8 rotating slots of 32 bytes at 0x300: a sequence number,
//   the six counts, the CRC; the newest slot with a good CRC wins at boot.
#pragma once
#include <stdint.h>

#include "relays.h"

enum { SIGNING_KEY_LEN = 32 };

// The stored key and timestamp; false (and zeros) when the record is blank or bad.
bool signing_record_load(uint8_t key[SIGNING_KEY_LEN], uint64_t *timestamp);
void signing_record_store(const uint8_t key[SIGNING_KEY_LEN], uint64_t timestamp);
void signing_record_clear();
uint64_t signing_record_timestamp();
void signing_record_store_timestamp(uint64_t timestamp);  // the key stays

struct RelayCounterStore {
    uint32_t saved[N_RELAY_PINS];  // the counts as last written
    uint32_t last_save_ms;
    uint32_t saves;
};
extern RelayCounterStore relay_counters;

void relay_counters_load(uint32_t ops[N_RELAY_PINS]);
// Writes the counts into the next slot when they changed since the last save (or force).
void relay_counters_save(const uint32_t ops[N_RELAY_PINS], uint32_t now_ms, bool force = false);
