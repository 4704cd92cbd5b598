// Relay logic, ported from rov_hil/model/relays.py (same algorithms, same parameters): continuous
// demands in [-1, 1] become levels -1/0/+1 by
// - synchronous time-proportioning (RELAY_MODE 0, as firmware_sim): a cycle shared by every
//   thruster, each relay on from the cycle's start for |demand| x cycle; pulses and gaps
//   shorter than the minimum pulse round to off/full and the difference is owed to later
//   cycles; at most one pick-up and one drop-out per relay per cycle;
// - a first-order sigma-delta per thruster (the model's "proportional");
// - a threshold with hysteresis (RELAY_MODE 1);
// never faster than the dwell, and within a switching budget: a token bucket per physical
// relay at its allowed rate (priority "wear": a switch-on the bucket cannot pay for, with its
// drop-out, is refused; switching off always happens). Then the contact sequencer turns
// levels into the ENABLE/REVERSE pins without ever moving a reversing contact under current.
#pragma once
#include <stdint.h>

enum { N_THRUSTERS = 3 };
enum RelayMode { RELAY_PROPORTIONAL = 0, RELAY_THRESHOLD = 1, RELAY_SYNCHRONOUS = 2 };

// Synchronous mode: pulses and gaps shorter than max(dwell, this x cycle) round to off/full
// (rov_hil/model/relays.py's min_pulse_s; tests/test_firmware_board_host.py reads this line).
static const float RELAY_MIN_PULSE_OF_CYCLE = 0.15f;

// The packaged vehicle's switching budget (rov_hil/vehicles/amc_rov_iv.toml [relay_budget]):
// 100 000 rated operations per relay, a 10 h target life, priority "wear".
struct RelayBudget {
    bool enabled;         // false: no budget (every switch made)
    bool wear_priority;   // refuse switch-ons the bucket cannot pay for
    float en_per_s, rev_per_s;  // allowed operations per second of one ENABLE / REVERSE relay
    float bucket_s;       // the bucket holds this many seconds of the allowed rate (60)
};

struct RelayConfig {
    uint8_t mode;
    float dwell_s;
    float on_thr;
    float off_thr;
    float cycle_s;
    RelayBudget budget;
};

// (ENABLE, REVERSE) operations of a level change in the safe sequence (rov_hil.core.wear).
void transition_ops(int8_t before, int8_t after, uint8_t *en, uint8_t *rev);

struct RelayChannel {
    int8_t level;
    bool switched;          // false: never switched (last_switch = -inf in the model)
    bool updated;           // last_update_ms valid
    uint32_t last_switch_ms;
    uint32_t last_update_ms;
    float error_s;          // integral of (demand - level) dt
    // synchronous mode
    bool cycle_valid;
    uint32_t cycle_k;
    int8_t cycle_sign;
    bool cycle_done;        // dropped out this cycle: no second pulse
    float cycle_on_s;       // on-time delivered in this cycle
    float cycle_carry_s;    // error integral at the cycle's start (owed on-time)
    // the budget's buckets (operations available)
    float en_tokens, rev_tokens;
    uint32_t refused;
    // a modulation of its own (rov_hil/model/relays.py set_channel): mode < 0 = the bank's
    int8_t own_mode;
    float own_cycle_s;  // 0 = the bank's
};

class RelayBank {
public:
    RelayChannel ch[N_THRUSTERS];
    RelayConfig cfg;
    uint32_t switches;

    bool bucket_valid;
    uint32_t bucket_ms;

    void reset();  // call after cfg is set: the buckets start full
    void command(uint32_t now_ms, const float demands[N_THRUSTERS]);
    void force_off(uint32_t now_ms);  // board._relays_off: levels to 0 when any is not
    void set_channel(uint8_t i, int8_t mode, float cycle_s) { ch[i].own_mode = mode; ch[i].own_cycle_s = cycle_s; }
    int8_t level(uint8_t i) const { return ch[i].level; }

private:
    void switch_to(RelayChannel &c, uint32_t now_ms, int8_t target);
    int8_t proportional(RelayChannel &c, float d, float cycle_s);
    int8_t threshold(RelayChannel &c, float d);
    int8_t synchronous(RelayChannel &c, float d, uint32_t k, float min_pulse);
    void new_cycle(RelayChannel &c, uint32_t k, int8_t sign);
    void refill(uint32_t now_ms);
    bool affordable(const RelayChannel &c, int8_t target) const;
    float capacity_en() const { return cfg.budget.en_per_s * cfg.budget.bucket_s; }
    float capacity_rev() const { return cfg.budget.rev_per_s * cfg.budget.bucket_s; }
};

// PORTA bits
enum {
    PIN_P_EN = 0, PIN_P_REV = 1, PIN_S_EN = 2, PIN_S_REV = 3, PIN_V_EN = 4, PIN_V_REV = 5, PIN_LIGHTS = 6,
};
enum { N_RELAY_PINS = 6 };
static const uint32_t RELAY_DEAD_US = 20000, RELAY_SETTLE_US = 10000;

// Levels -> pins. REVERSE changes only after its ENABLE has been low RELAY_DEAD_US; ENABLE
// rises only once REVERSE has held RELAY_SETTLE_US (microsecond clock: a dead time
// measured in whole milliseconds could be 19.x ms); at most one pin of a thruster changes
// per step. Counts every pin change (contact operations).
class Contacts {
public:
    bool en[N_THRUSTERS], rev[N_THRUSTERS];
    uint32_t en_low_us[N_THRUSTERS], rev_us[N_THRUSTERS];
    uint32_t ops[N_RELAY_PINS];  // port EN, port REV, stbd EN, stbd REV, vert EN, vert REV
    bool lights;

    void reset(uint32_t now_us);
    // Returns true when an ENABLE changed (a servo value changed).
    bool step(uint32_t now_us, const int8_t levels[N_THRUSTERS], bool lights_on);
    uint8_t porta() const;
    uint16_t servo_us(uint8_t i) const { return en[i] ? (rev[i] ? 1100 : 1900) : 1500; }
    bool all_low() const;
};
