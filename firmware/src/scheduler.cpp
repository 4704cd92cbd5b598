#include "scheduler.h"
#include "hal.h"

void Scheduler::init(Task *t, uint8_t count, uint32_t now_us, uint32_t window) {
    tasks = t;
    n = count;
    window_us = window;
    for (uint8_t i = 0; i < n; i++) {
        tasks[i].next_us = now_us;
        tasks[i].max_us = 0;
        tasks[i].runs = 0;
    }
    stats.window_start_us = now_us;
    stats.busy_us = 0;
    stats.loop_max_us = 0;
    stats.last_loop_max_us = 0;
    stats.last_idle_pct = 100.0f;
    stats.have_window = false;
}

bool Scheduler::run_once() {
    uint32_t loop_busy_ticks = 0;
    bool any = false;
    for (uint8_t i = 0; i < n; i++) {
        Task &t = tasks[i];
        uint32_t now = hal::micros();
        if (t.period_us && (int32_t)(now - t.next_us) < 0) continue;
        uint32_t t0 = hal::ticks();
        bool worked = t.fn(now);
        uint32_t dt = hal::ticks() - t0;
        if (t.period_us) {
            t.next_us += t.period_us;
            if ((int32_t)(now - t.next_us) >= 0) t.next_us = now + t.period_us;  // skip missed slots
        }
        if (worked) {
            any = true;
            loop_busy_ticks += dt;
            t.runs++;
            if (dt / 2 > t.max_us) t.max_us = dt / 2;
        }
    }
    uint32_t loop_us = loop_busy_ticks / 2;
    stats.busy_us += loop_us;
    if (loop_us > stats.loop_max_us) stats.loop_max_us = loop_us;
    uint32_t now = hal::micros();
    uint32_t elapsed = now - stats.window_start_us;
    if (elapsed >= window_us) {
        stats.last_loop_max_us = stats.loop_max_us;
        float busy = (float)stats.busy_us / (float)elapsed;
        stats.last_idle_pct = busy >= 1.0f ? 0.0f : 100.0f * (1.0f - busy);
        stats.have_window = true;
        stats.window_start_us = now;
        stats.busy_us = 0;
        stats.loop_max_us = 0;
    }
    return any;
}
