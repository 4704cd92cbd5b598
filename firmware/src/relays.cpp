#include "relays.h"
#include "util.h"
#include <math.h>

void RelayBank::reset() {
    for (uint8_t i = 0; i < N_THRUSTERS; i++) {
        ch[i].level = 0;
        ch[i].switched = false;
        ch[i].updated = false;
        ch[i].last_switch_ms = 0;
        ch[i].last_update_ms = 0;
        ch[i].error_s = 0.0f;
    }
    switches = 0;
}

static uint32_t dwell_ms(float dwell_s) { return (uint32_t)lroundf(dwell_s * 1000.0f); }

void RelayBank::command(uint32_t now_ms, const float demands[N_THRUSTERS]) {
    const uint32_t dwell = dwell_ms(cfg.dwell_s);
    for (uint8_t i = 0; i < N_THRUSTERS; i++) {
        RelayChannel &c = ch[i];
        float d = demands[i];
        d = is_finite(d) ? clampf(d, -1.0f, 1.0f) : 0.0f;
        if (c.updated) c.error_s += (d - c.level) * ((now_ms - c.last_update_ms) * 0.001f);
        c.last_update_ms = now_ms;
        c.updated = true;
        if (c.switched && (now_ms - c.last_switch_ms) < dwell) continue;
        int8_t target = cfg.mode == RELAY_PROPORTIONAL ? proportional(c, d) : threshold(c, d);
        switch_to(c, now_ms, target);
    }
}

void RelayBank::force_off(uint32_t now_ms) {
    bool any = false;
    for (uint8_t i = 0; i < N_THRUSTERS; i++) any |= ch[i].level != 0;
    if (!any) return;
    for (uint8_t i = 0; i < N_THRUSTERS; i++) {
        switch_to(ch[i], now_ms, 0);
        ch[i].last_update_ms = now_ms;
        ch[i].updated = true;
    }
}

void RelayBank::switch_to(RelayChannel &c, uint32_t now_ms, int8_t target) {
    if (target == c.level) return;
    c.level = target;
    c.last_switch_ms = now_ms;
    c.switched = true;
    switches++;
}

int8_t RelayBank::proportional(RelayChannel &c, float d) {
    float lo = floorf(d), hi = ceilf(d);
    if (lo == hi) {
        c.error_s = 0.0f;
        return (int8_t)lo;
    }
    // The relay sits at hi until it has delivered h seconds too much, then at lo until h
    // too little: the mean level is the demand, and a demand of 0.5 makes one cycle_s cycle.
    float h = cfg.cycle_s / 8.0f;
    c.error_s = clampf(c.error_s, -2.0f * h, 2.0f * h);
    if (c.level != (int8_t)lo && c.level != (int8_t)hi)
        return (int8_t)(fabsf(d - lo) <= fabsf(d - hi) ? lo : hi);
    if (c.level == (int8_t)hi && c.error_s < -h) return (int8_t)lo;
    if (c.level == (int8_t)lo && c.error_s > h) return (int8_t)hi;
    return c.level;
}

int8_t RelayBank::threshold(RelayChannel &c, float d) {
    float mag = fabsf(d);
    int8_t sign = signbit(d) ? -1 : 1;
    if (c.level != 0 && (mag < cfg.off_thr || sign != c.level))
        return d >= cfg.on_thr ? 1 : (d <= -cfg.on_thr ? -1 : 0);
    if (c.level == 0 && mag >= cfg.on_thr) return d > 0 ? 1 : -1;
    return c.level;
}

void Contacts::reset(uint32_t now_us) {
    for (uint8_t i = 0; i < N_THRUSTERS; i++) {
        en[i] = rev[i] = false;
        // Low since long before boot: the first reversal needs no dead time.
        en_low_us[i] = now_us - 1000000u;
        rev_us[i] = now_us - 1000000u;
    }
    lights = false;
}

bool Contacts::step(uint32_t now_us, const int8_t levels[N_THRUSTERS], bool lights_on) {
    bool changed = false;
    for (uint8_t i = 0; i < N_THRUSTERS; i++) {
        bool want_en = levels[i] != 0;
        bool want_rev = levels[i] < 0;
        if (en[i]) {
            if (!want_en || want_rev != rev[i]) {
                en[i] = false;  // cut the current first; the reversing contact waits
                en_low_us[i] = now_us;
                ops[2 * i]++;
                changed = true;
            }
        } else if (rev[i] != want_rev) {
            if (now_us - en_low_us[i] >= RELAY_DEAD_US) {
                rev[i] = want_rev;
                rev_us[i] = now_us;
                ops[2 * i + 1]++;
            }
        } else if (want_en && now_us - rev_us[i] >= RELAY_SETTLE_US) {
            en[i] = true;
            ops[2 * i]++;
            changed = true;
        }
    }
    lights = lights_on;
    return changed;
}

uint8_t Contacts::porta() const {
    uint8_t v = 0;
    for (uint8_t i = 0; i < N_THRUSTERS; i++) {
        if (en[i]) v |= (uint8_t)(1u << (2 * i));
        if (rev[i]) v |= (uint8_t)(1u << (2 * i + 1));
    }
    if (lights) v |= (uint8_t)(1u << PIN_LIGHTS);
    return v;
}

bool Contacts::all_low() const { return porta() == 0; }
