// EEPROM write-behind: jobs (address, length, RAM image) written one byte per EEPROM ready
// by the storage task, never busy-waiting (a byte takes 3.4 ms). Only bytes that differ are
// written (wear). A job queued again for the same address restarts from its first byte.
#pragma once
#include <stdint.h>

enum {
    EE_PARAMS = 0x000, EE_PARAMS_SIZE = 0x200,
    EE_SIGNING = 0x200,
    EE_COUNTERS = 0x300, EE_COUNTER_SLOTS = 8, EE_COUNTER_SLOT_SIZE = 32,
};

void storage_queue(uint16_t addr, const void *src, uint16_t len);
bool storage_task();  // true when it did work
bool storage_idle();
void storage_read(uint16_t addr, void *dst, uint16_t len);
