// Boot, the task table and housekeeping. Each concern has its own file:
//   link.cpp        the byte parser and its resynchronisation      signing.cpp  MAVLink signing
//   gcs.cpp         what each message does                         outbox.cpp   replies, STATUSTEXT
//   commands.cpp    arming, modes, COMMAND_LONG                    gcs_params.cpp  the parameter protocol
//   telemetry.cpp   the messages and the telemetry plan            sources.cpp  bus sensors and HIL
//   flight.cpp      the control tick, relays and pins              nav.cpp      attitude, depth, home
//   records.cpp     signing and relay-counter records in EEPROM    params.cpp   the parameter table
//   mission.cpp     the mission microservice (a kept mission, uploads, downloads)
#include "app.h"

#include "commands.h"
#include "flight.h"
#include "hal.h"
#include "link.h"
#include "mission.h"
#include "nav.h"
#include "outbox.h"
#include "params.h"
#include "pgm.h"
#include "records.h"
#include "signing.h"
#include "sources.h"
#include "storage.h"
#include "telemetry.h"

namespace {

enum {
    COUNTER_SAVE_MS = 60000,  // relay counters at most once a minute while they change
    LOOP_TEXT_MS = 30000,
    SENSOR_TEXT_MS = 10000,
    LOOP_WINDOW_US = 10000000ul,
    TEXT_LEN = MAVLINK_MSG_STATUSTEXT_FIELD_TEXT_LEN + 1,
};

bool task_storage(uint32_t now_us) { return storage_task(); }
bool task_housekeeping(uint32_t now_us);

// The tasks in the order each pass looks at them. Budgets: the longest run measured on the
// emulated board (bench/RESULTS.md "Board firmware") with a margin; rx includes one
// signature check (8-10 ms of SHA-256).
const TaskDef TASKS[] PROGMEM = {
    //   function           rate [Hz]  budget [us]  name
    TASK(task_rx,                   0,      12000, "rx"),
    TASK(task_control,            200,       2500, "ctl"),
    TASK(task_imu,                 50,       3500, "imu"),  // the rate of ATTITUDE, DLPF 20 Hz
    TASK(task_mag,                 50,       1000, "mag"),
    TASK(task_baro,               200,       1500, "baro"),
    TASK(task_adc,                 20,        200, "adc"),  // start, then read: 10 samples a second
    TASK(task_telemetry,          200,       3000, "tel"),
    TASK(task_output,               0,       4000, "out"),
    TASK(task_storage,              0,        100, "ee"),
    TASK(task_housekeeping,        10,        500, "hk"),
};
const uint8_t N_TASKS = sizeof(TASKS) / sizeof(TASKS[0]);

struct Board {
    Scheduler sched;
    TaskState tasks[N_TASKS];
    uint8_t reset_cause;
    uint32_t next_loop_text_ms, next_sensor_text_ms;
    uint8_t led_phase;
};
Board board;

void say_loop_figures() {
    Scheduler &s = board.sched;
    say(MAV_SEVERITY_INFO, FSTR("Loop max %lu us idle %.0f%% stack free %u B"),
        (unsigned long)s.stats.last_loop_max_us, (double)s.stats.last_idle_pct, (unsigned)hal::stack_free());
    // Which task made the worst loop: each task's longest run since the last report.
    char text[TEXT_LEN];
    s.format_max(text, sizeof(text), 0, 5);
    say_raw(MAV_SEVERITY_INFO, text);
    s.format_max(text, sizeof(text), 5, N_TASKS - 5);
    say_raw(MAV_SEVERITY_INFO, text);
    s.clear_max();
    s.format_overruns(text, sizeof(text));
    if (text[0]) say_raw(MAV_SEVERITY_NOTICE, text);
}

// Status LED (INTERFACE.md): 20 phases of 100 ms.
void led_step() {
    board.led_phase = (uint8_t)((board.led_phase + 1) % 20);
    uint8_t ph = board.led_phase;
    bool on;
    if (flight.fs.active()) on = ph & 1;
    else if (vehicle.armed) on = true;
    else if (sensors.hil_active()) on = (ph % 10) != 9;
    else if (sensors.bus.missing()) on = ph == 0 || ph == 2;
    else on = (ph % 10) < 5;
    hal::led(on);
}

bool task_housekeeping(uint32_t now_us) {
    uint32_t now = hal::millis();
    signing_tick();
    hil_check_lost(now);
    if (now - relay_counters.last_save_ms >= COUNTER_SAVE_MS) relay_counters_save(flight.contacts.ops, now);
    signing_announce(now);
    mission_tick(now);
    if ((int32_t)(now - board.next_sensor_text_ms) >= 0) {
        board.next_sensor_text_ms = now + SENSOR_TEXT_MS;
        // A cable fixed at the bench is found while disarmed.
        BusSensors &bus = sensors.bus;
        if (!vehicle.armed && !sensors.hil_active() && (bus.missing() || !bus.ak.present)) {
            bus.reprobe();
            bus.say_missing();
        }
    }
    if ((int32_t)(now - board.next_loop_text_ms) >= 0) {
        board.next_loop_text_ms = now + LOOP_TEXT_MS;
        say_loop_figures();
    }
    led_step();
    return true;
}

const char *reset_words_P(uint8_t c) {
    if (c & 8) return FSTR("watchdog");
    if (c & 4) return FSTR("brown-out");
    if (c & 2) return FSTR("external");
    if (c & 1) return FSTR("power-on");
    return FSTR("unknown");
}

}  // namespace

const Scheduler &app_scheduler() { return board.sched; }
uint8_t app_reset_cause() { return board.reset_cause; }

void app_setup() {
    hal::init();
    board.reset_cause = hal::reset_cause();
    flight_pins_off();
    uint8_t params_state = params_load();
    flight_setup();
    relay_counters_load(flight.contacts.ops);
    signing_load();
    nav_reset();
    sensors.bus.init();

    char words[12];
    const char *w = reset_words_P(board.reset_cause);
    uint8_t k = 0;
    for (; k + 1u < sizeof(words) && pgm_u8(w + k); k++) words[k] = (char)pgm_u8(w + k);
    words[k] = 0;
    say(MAV_SEVERITY_INFO, FSTR("ROV board 1.0 ready, reset: %s"), words);
    if (board.reset_cause & 8) say(MAV_SEVERITY_CRITICAL, FSTR("Watchdog reset: the loop hung, relays were dropped"));
    if (params_state) say(MAV_SEVERITY_NOTICE, FSTR("Params: EEPROM blank or bad, defaults loaded"));
    else say(MAV_SEVERITY_INFO, FSTR("Params loaded from EEPROM"));
    sensors.bus.say_found();
    sensors.bus.say_missing();

    uint32_t now = hal::millis();
    telemetry_start(now);
    board.next_sensor_text_ms = now + SENSOR_TEXT_MS;
    board.next_loop_text_ms = now + LOOP_TEXT_MS;
    relay_counters.last_save_ms = now;
    board.sched.init(TASKS, board.tasks, N_TASKS, hal::micros(), LOOP_WINDOW_US);
    hal::wdt_start();
}

void app_loop_once() {
    hal::wdt_kick();
    // Nothing worked this pass: sleep to the next interrupt (the time asleep is idle time, as
    // the spinning was; simavr skips it, and a real board draws less).
    if (!board.sched.run_once()) hal::idle();
}

void app_view(AppView *v) {
    v->armed = vehicle.armed;
    v->mode = vehicle.mode;
    v->failsafe = flight.fs.active();
    v->hil = sensors.hil_active();
    const BusSensors &bus = sensors.bus;
    v->imu_present = bus.mpu.present;
    v->mag_present = bus.ak.present;
    v->baro_present = bus.ms.present && bus.ms.crc_ok;
    v->porta = flight.contacts.porta();
    for (uint8_t i = 0; i < 3; i++) v->levels[i] = flight.bank.level(i);
    v->roll = navigation.ahrs.roll;
    v->pitch = navigation.ahrs.pitch;
    v->yaw = navigation.ahrs.yaw;
    v->depth_m = navigation.depth.depth_m;
    v->battery_V = sensors.battery.V;
    const LinkCounters &lc = link_counters;
    v->rx_frames = lc.rx_frames;
    v->crc_errors = lc.crc_errors;
    v->unknown_ids = lc.unknown_ids;
    v->sign_rejects = lc.sign_rejects;
    v->tx_skipped = telemetry.tx_skipped;
    v->replies_dropped = replies_dropped();
    v->loop_max_us = board.sched.stats.last_loop_max_us;
    v->idle_pct = board.sched.stats.last_idle_pct;
    for (uint8_t i = 0; i < N_RELAY_PINS; i++) v->relay_ops[i] = flight.contacts.ops[i];
    v->counter_saves = relay_counters.saves;
}
