#include "storage.h"
#include "hal.h"

namespace {
struct Job { uint16_t addr, len, pos; const uint8_t *src; };
enum { N_JOBS = 6 };
Job jobs[N_JOBS];
uint8_t n_jobs;
}  // namespace

void storage_queue(uint16_t addr, const void *src, uint16_t len) {
    for (uint8_t i = 0; i < n_jobs; i++) {
        if (jobs[i].addr == addr) {
            jobs[i].pos = 0;
            jobs[i].len = len;
            jobs[i].src = (const uint8_t *)src;
            return;
        }
    }
    if (n_jobs == N_JOBS) return;  // cannot happen with the fixed set of images; never blocks
    jobs[n_jobs].addr = addr;
    jobs[n_jobs].len = len;
    jobs[n_jobs].pos = 0;
    jobs[n_jobs].src = (const uint8_t *)src;
    n_jobs++;
}

bool storage_idle() { return n_jobs == 0; }

bool storage_task() {
    if (n_jobs == 0 || !hal::eeprom_ready()) return false;
    Job &j = jobs[0];
    // Skip bytes that already hold their value (bounded: 32 reads a call, ~10 us).
    for (uint8_t k = 0; k < 32 && j.pos < j.len; k++, j.pos++) {
        uint8_t v = j.src[j.pos];
        if (hal::eeprom_read(j.addr + j.pos) != v) {
            hal::eeprom_write(j.addr + j.pos, v);
            j.pos++;
            break;
        }
    }
    if (j.pos >= j.len) {
        for (uint8_t i = 1; i < n_jobs; i++) jobs[i - 1] = jobs[i];
        n_jobs--;
    }
    return true;
}

void storage_read(uint16_t addr, void *dst, uint16_t len) {
    uint8_t *d = (uint8_t *)dst;
    for (uint16_t i = 0; i < len; i++) d[i] = hal::eeprom_read(addr + i);
}
