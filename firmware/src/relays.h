// Relay logic, ported from hil/model/relays.py (same algorithm, same parameters): continuous
// demands in [-1, 1] become levels -1/0/+1 by time-proportioning (a first-order sigma-delta
// with hysteresis h = cycle/8 on the error integral, never switching faster than the dwell)
// or by a threshold with hysteresis. Then the contact sequencer turns levels into the
// ENABLE/REVERSE pins without ever moving a reversing contact under current.
#pragma once
#include <stdint.h>

enum { N_THRUSTERS = 3 };
enum RelayMode { RELAY_PROPORTIONAL = 0, RELAY_THRESHOLD = 1 };

struct RelayConfig {
    uint8_t mode;
    float dwell_s;
    float on_thr;
    float off_thr;
    float cycle_s;
};

struct RelayChannel {
    int8_t level;
    bool switched;          // false: never switched (last_switch = -inf in the model)
    bool updated;           // last_update_ms valid
    uint32_t last_switch_ms;
    uint32_t last_update_ms;
    float error_s;          // integral of (demand - level) dt
};

class RelayBank {
public:
    RelayChannel ch[N_THRUSTERS];
    RelayConfig cfg;
    uint32_t switches;

    void reset();
    void command(uint32_t now_ms, const float demands[N_THRUSTERS]);
    void force_off(uint32_t now_ms);  // board._relays_off: levels to 0 when any is not
    int8_t level(uint8_t i) const { return ch[i].level; }

private:
    void switch_to(RelayChannel &c, uint32_t now_ms, int8_t target);
    int8_t proportional(RelayChannel &c, float d);
    int8_t threshold(RelayChannel &c, float d);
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
// per step. Counts every pin change (contact operations, issue 14).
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
