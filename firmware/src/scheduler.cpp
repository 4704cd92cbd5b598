#include "scheduler.h"

#include "hal.h"
#include "pgm.h"
#include "text.h"

#if defined(__AVR__)
static TaskFn def_fn(const TaskDef *d) { return (TaskFn)pgm_read_word(&d->fn); }
#else
static TaskFn def_fn(const TaskDef *d) { return d->fn; }
#endif

void Scheduler::init(const TaskDef *d, TaskState *s, uint8_t count, uint32_t now_us, uint32_t window) {
    defs = d;
    state = s;
    n = count > MAX_TASKS ? (uint8_t)MAX_TASKS : count;
    window_us = window;
    for (uint8_t i = 0; i < n; i++) {
        state[i].next_us = now_us;
        state[i].max_us = 0;
        state[i].runs = 0;
        state[i].overruns = 0;
        reported_overruns[i] = 0;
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
        TaskState &t = state[i];
        uint32_t period = pgm_u32(&defs[i].period_us);
        uint32_t now = hal::micros();
        if (period && (int32_t)(now - t.next_us) < 0) continue;
        uint32_t t0 = hal::ticks();
        bool worked = def_fn(&defs[i])(now);
        uint32_t dt = hal::ticks() - t0;
        if (period) {
            t.next_us += period;
            if ((int32_t)(now - t.next_us) >= 0) t.next_us = now + period;  // skip missed slots
        }
        if (worked) {
            any = true;
            loop_busy_ticks += dt;
            t.runs++;
            uint32_t us = dt / 2;
            if (us > t.max_us) t.max_us = us;
            if (us > pgm_u16(&defs[i].budget_us) && t.overruns < 0xFFFF) t.overruns++;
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

void Scheduler::name(uint8_t i, char out[TASK_NAME_LEN]) const {
    pgm_memcpy(out, defs[i].name, TASK_NAME_LEN);
    out[TASK_NAME_LEN - 1] = 0;
}

uint16_t Scheduler::budget_us(uint8_t i) const { return pgm_u16(&defs[i].budget_us); }

void Scheduler::clear_max() {
    for (uint8_t i = 0; i < n; i++) state[i].max_us = 0;
}

// Appends " name value" for each task to out (cut at len - 1 characters, as a STATUSTEXT is).
static void append(char *out, uint8_t len, uint8_t &used, const char *name, unsigned long value) {
    if (used + 1 >= len) return;
    text_format(out + used, (uint8_t)(len - used), FSTR(" %s %lu"), name, value);
    while (used + 1 < len && out[used]) used++;
}

void Scheduler::format_max(char *out, uint8_t len, uint8_t from, uint8_t count) const {
    text_format(out, len, FSTR("Tmax us"));
    uint8_t used = 7;
    char nm[TASK_NAME_LEN];
    for (uint8_t i = from; i < from + count && i < n; i++) {
        name(i, nm);
        append(out, len, used, nm, (unsigned long)state[i].max_us);
    }
}

void Scheduler::format_overruns(char *out, uint8_t len) {
    out[0] = 0;
    uint8_t used = 0;
    char nm[TASK_NAME_LEN];
    for (uint8_t i = 0; i < n; i++) {
        uint16_t over = (uint16_t)(state[i].overruns - reported_overruns[i]);
        reported_overruns[i] = state[i].overruns;
        if (!over) continue;
        if (!used) {
            text_format(out, len, FSTR("Over budget"));
            used = 11;
        }
        name(i, nm);
        append(out, len, used, nm, (unsigned long)over);
    }
}
