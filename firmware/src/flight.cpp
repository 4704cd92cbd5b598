#include "flight.h"

#include "commands.h"
#include "hal.h"
#include "nav.h"
#include "outbox.h"
#include "params.h"
#include "records.h"
#include "telemetry.h"

Flight flight;

namespace {

// The relay bank's settings from the parameters, as firmware_sim applies them: RELAY_MODE 0
// synchronous time-proportioning, 1 threshold; the packaged vehicle's switching budget.
void relay_config() {
    RelayConfig &c = flight.bank.cfg;
    c.mode = g_param[P_RELAY_MODE] >= 0.5f ? RELAY_THRESHOLD : RELAY_SYNCHRONOUS;
    c.dwell_s = g_param[P_RELAY_DWELL_S];
    c.on_thr = g_param[P_RELAY_ON_THR];
    c.off_thr = g_param[P_RELAY_OFF_THR];
    c.cycle_s = g_param[P_RELAY_CYCLE_S];
    // The packaged vehicle's switching budget (generated into params_table.h).
    c.budget.enabled = RELAY_BUDGET_ENABLED;
    c.budget.wear_priority = RELAY_BUDGET_WEAR_PRIORITY;
    c.budget.en_per_s = RELAY_BUDGET_EN_PER_S;
    c.budget.rev_per_s = RELAY_BUDGET_REV_PER_S;
    c.budget.bucket_s = RELAY_BUDGET_BUCKET_S;
}

// Levels to pins through the contact sequencer, and the report of any ENABLE change.
void apply_outputs(uint32_t now) {
    Flight &f = flight;
    int8_t levels[3] = {f.bank.level(0), f.bank.level(1), f.bank.level(2)};
    bool lights = vehicle.armed && vehicle.lights_req && !f.fs.active();
    bool changed = f.contacts.step(hal::micros(), levels, lights);
    hal::relays_write(f.contacts.porta());
    if (changed) {
        // Reported in the tick of the change, stamped with the pin write, ahead of any
        // periodic report (task_telemetry skips its own while this one waits).
        push_reply(R_SERVO, 0, pack_servo(), hal::micros());
    }
    if (f.save_at_rest && f.contacts.all_low()) {
        f.save_at_rest = false;
        relay_counters_save(f.contacts.ops, now);
    }
}

AutopilotGains gains() {
    AutopilotGains g = {g_param[P_DEPTH_KP], g_param[P_DEPTH_KI], g_param[P_DEPTH_KD], g_param[P_DEPTH_BAND_M],
                        g_param[P_DEPTH_DEADZONE], g_param[P_HDG_KP], g_param[P_HDG_KI], g_param[P_HDG_KD],
                        g_param[P_HDG_BAND_RAD], g_param[P_HDG_DEADZONE], g_param[P_SURFACE_DEPTH_M],
                        g_param[P_STEER_TIMED], g_param[P_STEER_BAND_RAD], g_param[P_STEER_LEAD_S],
                        g_param[P_STEER_GAP_S], g_param[P_STEER_SURGE_CYC], g_param[P_STEER_TURN_RAD],
                        g_param[P_PIVOT_TURN_RAD], g_param[P_STEER_TRIM], g_param[P_STEER_TRIM_KI],
                        g_param[P_STEER_TRIM_KP]};
    return g;
}

// The laws run once per attitude sample (50 Hz, as firmware_sim's autopilot and hil sim), in
// phase with the samples whenever a mode starts; between samples the demands hold
// (recomputing them at 200 Hz from the same measurements only adds relay operations).
// Without samples (HIL bridge gone) they still run every 50 ms.
void mode_demands(uint32_t now, float d[3]) {
    HeldDemands &h = flight.held;
    uint32_t samples = navigation.attitude_samples;
    if (h.valid && h.mode == vehicle.mode && h.samples == samples && now - h.ms < 50) {
        for (uint8_t i = 0; i < 3; i++) d[i] = h.d[i];
        return;
    }
    flight.autopilot.set_gains(gains());
    const Ahrs &a = navigation.ahrs;
    Nav nav = {navigation.depth.depth_m, navigation.depth.rate_m_s, a.yaw, a.rates.z};
    flight.autopilot.update(vehicle.mode, now, nav, vehicle.pilot, d);
    h.valid = true;
    h.mode = vehicle.mode;
    h.ms = now;
    h.samples = samples;
    for (uint8_t i = 0; i < 3; i++) h.d[i] = d[i];
}

}  // namespace

void flight_pins_off() {
    flight.contacts.reset(hal::micros());
    hal::relays_write(0);
}

void flight_setup() {
    relay_config();
    flight.bank.reset();  // after its settings: the budget's buckets start full
    // The vertical thruster keeps its own short sigma-delta; the main pair shares the cycle.
    flight.bank.set_channel(RELAY_VERTICAL_CHANNEL, RELAY_PROPORTIONAL, RELAY_VERTICAL_CYCLE_S);
    flight.autopilot.reset();
    flight.autopilot.steering.forget_trim();
    flight.fs.reset();
}

void flight_events(const FsEvent *ev, uint8_t n) {
    for (uint8_t i = 0; i < n; i++) {
        char buf[MAVLINK_MSG_STATUSTEXT_FIELD_TEXT_LEN + 1];
        fs_event_text(ev[i], buf, sizeof(buf));
        bool serious = ev[i].kind == FS_GCS || ev[i].kind == FS_PILOT;
        say_raw(serious ? MAV_SEVERITY_CRITICAL : MAV_SEVERITY_NOTICE, buf);
        if (ev[i].neutral) vehicle.pilot = NEUTRAL_PILOT;
        if (ev[i].disarm) disarm(0);
    }
}

void flight_armed(uint32_t now) {
    flight.fs.armed(now);
    flight.autopilot.reset();
    flight.held.valid = false;
}

void flight_disarmed(uint32_t now) {
    flight.bank.force_off(now);
    flight.save_at_rest = true;  // once every contact is open: the counts include the disarm itself
    apply_outputs(now);
}

bool task_control(uint32_t now_us) {
    uint32_t now = hal::millis();
    FsConfig cfg = {g_param[P_FS_GCS_ENABLE] >= 0.5f, g_param[P_FS_GCS_TIMEOUT], g_param[P_FS_PILOT_INPUT] >= 0.5f,
                    g_param[P_FS_PILOT_TIMEOUT]};
    FsEvent ev[2];
    flight_events(ev, flight.fs.check(now, vehicle.armed, vehicle.mode == MODE_MANUAL, cfg, ev));
    relay_config();
    if (vehicle.armed) {
        float d[3] = {0, 0, 0};
        if (vehicle.mode == MODE_MANUAL) manual_demands(vehicle.pilot, d);
        else mode_demands(now, d);
        flight.bank.command(now, d);
    } else {
        flight.bank.force_off(now);
    }
    apply_outputs(now);
    return true;
}
