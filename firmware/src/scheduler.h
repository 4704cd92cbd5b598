// A table of tasks run from the main loop, each at its period, with its run time measured
// on the Timer1 clock. A task returns whether it did work: only working time counts as
// busy, so the idle share is the loop's time spent finding nothing to do.
#pragma once
#include <stdint.h>

typedef bool (*TaskFn)(uint32_t now_us);

struct Task {
    TaskFn fn;
    uint32_t period_us;  // 0: every loop
    const char *name_P;
    uint32_t next_us;
    uint32_t max_us;
    uint32_t runs;
};

struct LoopStats {
    uint32_t window_start_us;
    uint32_t busy_us;         // this window
    uint32_t loop_max_us;     // this window
    // the last complete window
    uint32_t last_loop_max_us;
    float last_idle_pct;
    bool have_window;
};

class Scheduler {
public:
    Task *tasks;
    uint8_t n;
    LoopStats stats;
    uint32_t window_us;

    void init(Task *t, uint8_t count, uint32_t now_us, uint32_t window);
    bool run_once();  // one pass over the due tasks; true when one of them worked
};
