#include "records.h"

#include <stddef.h>
#include <string.h>

#include "storage.h"
#include "util.h"

RelayCounterStore relay_counters;

namespace {

struct __attribute__((packed)) SignImage {
    uint8_t magic[2];
    uint8_t key[SIGNING_KEY_LEN];
    uint64_t timestamp;
    uint16_t crc;
};
SignImage simg;  // the RAM image the write-behind copies from

struct CounterSlot {
    uint32_t seq;
    uint32_t ops[N_RELAY_PINS];
    uint16_t crc;
    uint16_t spare;
};
CounterSlot cslot;
uint8_t cslot_index;

void store_signing() {
    simg.crc = crc16_ccitt(0xFFFF, (const uint8_t *)&simg, offsetof(SignImage, crc));
    storage_queue(EE_SIGNING, &simg, sizeof(simg));
}

}  // namespace

bool signing_record_load(uint8_t key[SIGNING_KEY_LEN], uint64_t *timestamp) {
    storage_read(EE_SIGNING, &simg, sizeof(simg));
    bool ok = simg.magic[0] == 0x53 && simg.magic[1] == 0x4B &&
              simg.crc == crc16_ccitt(0xFFFF, (const uint8_t *)&simg, offsetof(SignImage, crc));
    if (!ok) memset(&simg, 0, sizeof(simg));
    memcpy(key, simg.key, SIGNING_KEY_LEN);
    *timestamp = simg.timestamp;
    return ok;
}

void signing_record_store(const uint8_t key[SIGNING_KEY_LEN], uint64_t timestamp) {
    simg.magic[0] = 0x53;
    simg.magic[1] = 0x4B;
    memcpy(simg.key, key, SIGNING_KEY_LEN);
    simg.timestamp = timestamp;
    store_signing();
}

void signing_record_clear() {
    memset(&simg, 0, sizeof(simg));
    store_signing();
}

uint64_t signing_record_timestamp() { return simg.timestamp; }

void signing_record_store_timestamp(uint64_t timestamp) {
    simg.timestamp = timestamp;
    store_signing();
}

void relay_counters_load(uint32_t ops[N_RELAY_PINS]) {
    bool found = false;
    CounterSlot s;
    for (uint8_t i = 0; i < EE_COUNTER_SLOTS; i++) {
        storage_read(EE_COUNTERS + i * EE_COUNTER_SLOT_SIZE, &s, sizeof(s));
        if (s.crc != crc16_ccitt(0xFFFF, (const uint8_t *)&s, offsetof(CounterSlot, crc))) continue;
        if (!found || s.seq > cslot.seq) {
            cslot = s;
            cslot_index = i;
            found = true;
        }
    }
    if (!found) {
        memset(&cslot, 0, sizeof(cslot));
        cslot_index = EE_COUNTER_SLOTS - 1;
    }
    for (uint8_t i = 0; i < N_RELAY_PINS; i++) ops[i] = relay_counters.saved[i] = cslot.ops[i];
}

void relay_counters_save(const uint32_t ops[N_RELAY_PINS], uint32_t now, bool force) {
    bool changed = force;
    for (uint8_t i = 0; i < N_RELAY_PINS; i++) changed |= ops[i] != relay_counters.saved[i];
    if (!changed) return;
    cslot.seq++;
    for (uint8_t i = 0; i < N_RELAY_PINS; i++) cslot.ops[i] = relay_counters.saved[i] = ops[i];
    cslot.spare = 0;
    cslot.crc = crc16_ccitt(0xFFFF, (const uint8_t *)&cslot, offsetof(CounterSlot, crc));
    cslot_index = (uint8_t)((cslot_index + 1) % EE_COUNTER_SLOTS);
    storage_queue(EE_COUNTERS + cslot_index * EE_COUNTER_SLOT_SIZE, &cslot, sizeof(cslot));
    relay_counters.last_save_ms = now;
    relay_counters.saves++;
}
