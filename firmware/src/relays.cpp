#include "relays.h"
#include "util.h"
#include <math.h>

void transition_ops(int8_t before, int8_t after, uint8_t *en, uint8_t *rev) {
    bool en0 = before != 0, rev0 = before < 0, en1 = after != 0, rev1 = after < 0;
    if (rev0 != rev1) {
        // REV may only move with EN low: EN drops first (if high) and picks up after (if wanted).
        *en = (uint8_t)(en0 + en1);
        *rev = 1;
    } else {
        *en = en0 != en1;
        *rev = 0;
    }
}

void RelayBank::reset() {
    for (uint8_t i = 0; i < N_THRUSTERS; i++) {
        RelayChannel &c = ch[i];
        c.level = 0;
        c.switched = false;
        c.updated = false;
        c.last_switch_ms = 0;
        c.last_update_ms = 0;
        c.error_s = 0.0f;
        c.cycle_valid = false;
        c.cycle_k = 0;
        c.cycle_sign = 0;
        c.cycle_done = false;
        c.cycle_on_s = 0.0f;
        c.cycle_carry_s = 0.0f;
        c.en_tokens = capacity_en();
        c.rev_tokens = capacity_rev();
        c.refused = 0;
        c.own_mode = -1;
        c.own_cycle_s = 0.0f;
    }
    bucket_valid = false;
    switches = 0;
}

static uint32_t dwell_ms(float dwell_s) { return (uint32_t)lroundf(dwell_s * 1000.0f); }

void RelayBank::refill(uint32_t now_ms) {
    if (!cfg.budget.enabled) return;
    if (bucket_valid && (int32_t)(now_ms - bucket_ms) > 0) {
        float dt = (now_ms - bucket_ms) * 0.001f;
        const float add_en = cfg.budget.en_per_s * dt, add_rev = cfg.budget.rev_per_s * dt;
        const float cap_en = capacity_en(), cap_rev = capacity_rev();
        for (uint8_t i = 0; i < N_THRUSTERS; i++) {
            float e = ch[i].en_tokens + add_en, r = ch[i].rev_tokens + add_rev;
            ch[i].en_tokens = e < cap_en ? e : cap_en;
            ch[i].rev_tokens = r < cap_rev ? r : cap_rev;
        }
    }
    if (!bucket_valid || (int32_t)(now_ms - bucket_ms) > 0) bucket_ms = now_ms;
    bucket_valid = true;
}

bool RelayBank::affordable(const RelayChannel &c, int8_t target) const {
    // Priority "wear": a switch-on needs the operations it costs and the drop-out after it.
    if (!cfg.budget.enabled || !cfg.budget.wear_priority || target == 0) return true;
    uint8_t en, rev, back_en, back_rev;
    transition_ops(c.level, target, &en, &rev);
    transition_ops(target, 0, &back_en, &back_rev);
    return c.en_tokens >= en + back_en && c.rev_tokens >= rev + back_rev;
}

void RelayBank::command(uint32_t now_ms, const float demands[N_THRUSTERS]) {
    const uint32_t dwell = dwell_ms(cfg.dwell_s);
    refill(now_ms);
    // Synchronous mode's cycle number and minimum pulse, once a tick (a 32-bit division costs
    // the AVR 600 cycles). Cycles on the millisecond grid (cycle >= 10 ms): k never suffers
    // float rounding.
    uint32_t k = 0;
    float min_pulse = 0.0f;
    if (cfg.mode == RELAY_SYNCHRONOUS) {
        uint32_t cycle_ms = (uint32_t)lroundf(cfg.cycle_s * 1000.0f);
        k = now_ms / (cycle_ms ? cycle_ms : 1);
        float share = RELAY_MIN_PULSE_OF_CYCLE * cfg.cycle_s;
        min_pulse = cfg.dwell_s > share ? cfg.dwell_s : share;
    }
    for (uint8_t i = 0; i < N_THRUSTERS; i++) {
        RelayChannel &c = ch[i];
        float d = demands[i];
        d = is_finite(d) ? clampf(d, -1.0f, 1.0f) : 0.0f;
        float dt = 0.0f;
        if (c.updated) {
            dt = (now_ms - c.last_update_ms) * 0.001f;
            c.error_s += (d - c.level) * dt;
        }
        c.last_update_ms = now_ms;
        c.updated = true;
        bool dwelling = c.switched && (now_ms - c.last_switch_ms) < dwell;
        const uint8_t mode = c.own_mode >= 0 ? (uint8_t)c.own_mode : cfg.mode;
        int8_t target;
        if (mode == RELAY_SYNCHRONOUS) {
            c.cycle_on_s += (c.level != 0 ? 1.0f : 0.0f) * dt;
            target = synchronous(c, d, k, min_pulse);
        } else if (dwelling) {
            continue;
        } else if (mode == RELAY_PROPORTIONAL) {
            target = proportional(c, d, c.own_cycle_s > 0 ? c.own_cycle_s : cfg.cycle_s);
        } else {
            target = threshold(c, d);
        }
        if (target != c.level && dwelling) continue;
        if (target != c.level && !affordable(c, target)) {
            c.refused++;
            continue;
        }
        switch_to(c, now_ms, target);
    }
}

void RelayBank::force_off(uint32_t now_ms) {
    bool any = false;
    for (uint8_t i = 0; i < N_THRUSTERS; i++) any |= ch[i].level != 0;
    if (!any) return;
    refill(now_ms);
    for (uint8_t i = 0; i < N_THRUSTERS; i++) {
        switch_to(ch[i], now_ms, 0);
        ch[i].last_update_ms = now_ms;
        ch[i].updated = true;
    }
}

void RelayBank::switch_to(RelayChannel &c, uint32_t now_ms, int8_t target) {
    if (target == c.level) return;
    uint8_t en, rev;
    transition_ops(c.level, target, &en, &rev);
    c.en_tokens -= en;
    c.rev_tokens -= rev;
    c.level = target;
    c.last_switch_ms = now_ms;
    c.switched = true;
    switches++;
}

void RelayBank::new_cycle(RelayChannel &c, uint32_t k, int8_t sign) {
    if (sign != c.cycle_sign) c.error_s = 0.0f;  // what a forward demand was owed means nothing in reverse
    float cap = 0.5f * cfg.cycle_s;
    c.error_s = clampf(c.error_s, -cap, cap);
    c.cycle_valid = true;
    c.cycle_k = k;
    c.cycle_sign = sign;
    c.cycle_carry_s = c.error_s;
    c.cycle_on_s = 0.0f;
    c.cycle_done = false;
}

int8_t RelayBank::synchronous(RelayChannel &c, float d, uint32_t k, float min_pulse) {
    const float cycle = cfg.cycle_s;
    int8_t sign = d > 0 ? 1 : (d < 0 ? -1 : 0);
    if (!c.cycle_valid || k != c.cycle_k) new_cycle(c, k, sign);
    if (sign == 0) return 0;
    if (sign != c.cycle_sign) {
        if (c.level != 0) return 0;  // the demand changed sign: drop out first (through off)
        new_cycle(c, k, sign);        // off already: the new sign's pulse may start now
    }
    // This cycle's on-time: the demand's plus what earlier cycles owe, rounded to none or
    // all of the cycle when a pulse or a gap would be shorter than the minimum pulse.
    float request = fabsf(d) * cycle + sign * c.cycle_carry_s;
    if (request > cycle - min_pulse) return sign;
    if (c.level == sign) {
        if (c.cycle_on_s + 1e-6f >= request) {
            c.cycle_done = true;
            return 0;
        }
        return sign;
    }
    if (c.cycle_done || request < min_pulse) return 0;
    return c.cycle_on_s + 1e-6f < request ? sign : 0;
}

int8_t RelayBank::proportional(RelayChannel &c, float d, float cycle_s) {
    float lo = floorf(d), hi = ceilf(d);
    if (lo == hi) {
        c.error_s = 0.0f;
        return (int8_t)lo;
    }
    // The relay sits at hi until it has delivered h seconds too much, then at lo until h
    // too little: the mean level is the demand, and a demand of 0.5 makes one cycle_s cycle.
    float h = cycle_s / 8.0f;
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
