#include "gcs_params.h"

#include <string.h>

#include "app.h"
#include "flight.h"
#include "hal.h"
#include "outbox.h"
#include "params.h"
#include "pgm.h"

namespace {

int16_t stream_next = -1;  // the next index the list stream sends, -1: none

void say_unknown(const char *id) {
    char name[PARAM_NAME_LEN + 1];
    memcpy(name, id, PARAM_NAME_LEN);
    name[PARAM_NAME_LEN] = 0;
    say(MAV_SEVERITY_WARNING, FSTR("unknown parameter %s"), name);
}

}  // namespace

void send_param(uint16_t index) {
    char name[PARAM_NAME_LEN + 1];
    param_name((uint8_t)index, name);
    // Integer parameters travel C-cast: their value as the float, their type as it is.
    mavlink_msg_param_value_send(MAVLINK_COMM_0, name, param_get((uint8_t)index), param_type((uint8_t)index), P_COUNT,
                                 index);
}

void param_set_msg(const mavlink_param_set_t &p) {
    int8_t id = param_find(p.param_id, sizeof(p.param_id));
    if (id < 0) {
        say_unknown(p.param_id);
        return;
    }
    char why[MAVLINK_MSG_STATUSTEXT_FIELD_TEXT_LEN + 1];
    if (!param_set((uint8_t)id, p.param_value, why, sizeof(why))) say_raw(MAV_SEVERITY_WARNING, why);
    push_reply(R_PARAM, (uint16_t)id);  // the new value, or the old one when refused
}

void param_read_msg(const mavlink_param_request_read_t &p) {
    if (p.param_index >= 0) {
        if (p.param_index < P_COUNT) push_reply(R_PARAM, (uint16_t)p.param_index);
        else say(MAV_SEVERITY_WARNING, FSTR("no parameter with index %d"), (int)p.param_index);
        return;
    }
    int8_t id = param_find(p.param_id, sizeof(p.param_id));
    if (id >= 0) push_reply(R_PARAM, (uint16_t)id);
    else say_unknown(p.param_id);
}

void param_stream_start() { stream_next = 0; }

bool param_stream_pending() { return stream_next >= 0; }

void param_stream_send_next() {
    send_param((uint16_t)stream_next);
    stream_next = (int16_t)(stream_next + 1 >= P_COUNT ? -1 : stream_next + 1);
}

// The board's figures behind the read-only parameters (params.h).
float param_dynamic(uint8_t id) {
    if (id >= P_RLY_OPS_P_EN && id <= P_RLY_OPS_V_REV) return (float)flight.contacts.ops[id - P_RLY_OPS_P_EN];
    const LoopStats &s = app_scheduler().stats;
    switch (id) {
    case P_LOOP_MAX_US: return (float)(s.have_window ? s.last_loop_max_us : s.loop_max_us);
    case P_LOOP_IDLE_PCT: {
        if (s.have_window) return s.last_idle_pct;
        // Before the first 10 s window: the share so far.
        uint32_t elapsed = hal::micros() - s.window_start_us;
        float busy = elapsed ? (float)s.busy_us / (float)elapsed : 0.0f;
        return busy >= 1.0f ? 0.0f : 100.0f * (1.0f - busy);
    }
    case P_STACK_FREE_B: return (float)hal::stack_free();
    case P_RESET_CAUSE: return (float)app_reset_cause();
    default: return 0.0f;
    }
}
