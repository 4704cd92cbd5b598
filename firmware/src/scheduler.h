// The main loop's task table, as ArduPilot's AP_Scheduler has it: each task is a function
// with a name, a rate and a time budget, declared once in a table in flash (TASK below);
// its run-time figures (next due time, longest run, overruns) live in RAM beside it.
// A task returns whether it did work: only working time counts as busy, so the idle share
// is the loop's time spent finding nothing to do. Run times are measured on the Timer1
// clock; a run longer than the task's budget is counted as an overrun.
#pragma once
#include <stdint.h>

typedef bool (*TaskFn)(uint32_t now_us);

enum { TASK_NAME_LEN = 6, MAX_TASKS = 12 };

struct TaskDef {
    TaskFn fn;
    uint32_t period_us;  // 0: every pass of the loop
    uint16_t budget_us;  // the longest one run may take
    char name[TASK_NAME_LEN];
};

// One entry of a task table: TASK(task_control, 200, 2000, "ctl") runs task_control at 200 Hz
// with a 2 ms budget; a rate of 0 runs it on every pass of the loop.
#define TASK(fn, rate_hz, budget_us, name) {fn, task_period_us(rate_hz), budget_us, name}
constexpr uint32_t task_period_us(uint16_t rate_hz) { return rate_hz ? 1000000ul / rate_hz : 0ul; }

struct TaskState {
    uint32_t next_us;
    uint32_t max_us;    // longest run since the last report (clear_max)
    uint32_t runs;
    uint16_t overruns;  // runs over the budget since boot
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
    LoopStats stats;

    // defs: a table in flash (PROGMEM); state: one entry per task; count <= MAX_TASKS.
    void init(const TaskDef *defs, TaskState *state, uint8_t count, uint32_t now_us, uint32_t window_us);
    bool run_once();  // one pass over the due tasks; true when one of them worked
    uint8_t count() const { return n; }
    const TaskState &task(uint8_t i) const { return state[i]; }
    void name(uint8_t i, char out[TASK_NAME_LEN]) const;
    uint16_t budget_us(uint8_t i) const;
    void clear_max();
    // "Tmax us rx 1343 ctl 935 ...": the longest run of tasks [from, from + count), by name.
    void format_max(char *out, uint8_t len, uint8_t from, uint8_t count) const;
    // "Over budget rx 2 tel 1": the tasks that overran since the last call, or "" when none.
    void format_overruns(char *out, uint8_t len);

private:
    const TaskDef *defs;
    TaskState *state;
    uint16_t reported_overruns[MAX_TASKS];
    uint8_t n;
    uint32_t window_us;
};
