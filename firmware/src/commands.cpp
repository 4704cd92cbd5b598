#include "commands.h"

#include <math.h>

#include "flight.h"
#include "hal.h"
#include "outbox.h"
#include "params.h"
#include "pgm.h"
#include "signing.h"
#include "sources.h"
#include "telemetry.h"
#include "text.h"
#include "util.h"

VehicleState vehicle = {false, MODE_MANUAL, {0, 0, 500, 0}, false};

namespace {

enum { N_UNSUPPORTED = 8, NO_REPLY = 0xFF };

// Commands already answered UNSUPPORTED with words: each is said once.
struct Unsupported {
    uint16_t cmd[N_UNSUPPORTED];
    uint8_t n;
};
Unsupported unsupported;

uint8_t arm_disarm(float p1, uint32_t now) {
    if (p1 == 1.0f) return arm(now);
    if (p1 == 0.0f) {
        disarm(FSTR("Disarmed by GCS"));
        return MAV_RESULT_ACCEPTED;
    }
    char w[20];
    text_format(w, sizeof(w), FSTR("%g"), (double)p1);
    if (isnan(p1)) text_format(w, sizeof(w), FSTR("nan"));
    say(MAV_SEVERITY_WARNING, FSTR("Arm/disarm refused: param1 %s not 1 or 0"), w);
    return MAV_RESULT_DENIED;
}

uint8_t set_relay(float relay, float on) {
    if (relay != 0.0f || !(on == 0.0f || on == 1.0f)) {
        say(MAV_SEVERITY_WARNING, FSTR("Relay command refused: only relay 0 (lights) 0/1"));
        return MAV_RESULT_DENIED;
    }
    if (!vehicle.armed && on == 1.0f) {
        say(MAV_SEVERITY_WARNING, FSTR("Lights refused: disarmed"));
        return MAV_RESULT_DENIED;
    }
    vehicle.lights_req = on == 1.0f;
    return MAV_RESULT_ACCEPTED;
}

void unsupported_command(uint16_t cmd) {
    for (uint8_t i = 0; i < unsupported.n; i++)
        if (unsupported.cmd[i] == cmd) return;
    if (unsupported.n < N_UNSUPPORTED) unsupported.cmd[unsupported.n++] = cmd;
    say(MAV_SEVERITY_NOTICE, FSTR("Command %u not supported"), (unsigned)cmd);
}

}  // namespace

bool prearm(uint32_t now, bool report) {
    if (!sensors.active().prearm(now, report)) return false;
    float min_v = g_param[P_BATT_ARM_V];
    const Battery &b = sensors.battery;
    if (min_v > 0 && (!b.have || b.V < min_v)) {
        if (report) say(MAV_SEVERITY_CRITICAL, FSTR("Arm refused: battery %.1f V < %g"), (double)b.V, (double)min_v);
        return false;
    }
    return true;
}

uint8_t arm(uint32_t now) {
    if (!prearm(now, true)) return MAV_RESULT_DENIED;
    if (!vehicle.armed) {
        vehicle.armed = true;
        vehicle.pilot = NEUTRAL_PILOT;
        flight_armed(now);
        char name[12];
        mode_name(vehicle.mode, name, sizeof(name));
        say(MAV_SEVERITY_INFO, FSTR("Armed in %s"), name);
    }
    return MAV_RESULT_ACCEPTED;
}

void disarm(const char *text_P) {
    uint32_t now = hal::millis();
    if (vehicle.armed) {
        vehicle.armed = false;
        if (text_P) say(MAV_SEVERITY_INFO, text_P);
    }
    vehicle.lights_req = false;
    flight_disarmed(now);  // ENABLE drops now, reported before the command's ACK
    signing_save_timestamp();
}

const char *mode_name_P(uint8_t m) {
    switch (m) {
    case MODE_STABILIZE: return FSTR("STABILIZE");
    case MODE_ALT_HOLD: return FSTR("ALT_HOLD");
    case MODE_AUTO: return FSTR("AUTO");
    case MODE_GUIDED: return FSTR("GUIDED");
    case MODE_SURFACE: return FSTR("SURFACE");
    case MODE_POSHOLD: return FSTR("POSHOLD");
    case MODE_MANUAL: return FSTR("MANUAL");
    default: return 0;
    }
}

void mode_name(uint8_t m, char *out, uint8_t n) {
    const char *p = mode_name_P(m);
    uint8_t i = 0;
    if (p)
        for (; i + 1 < n && pgm_u8(p + i); i++) out[i] = (char)pgm_u8(p + i);
    out[i] = 0;
}

namespace {

uint8_t set_mode(float custom, bool from_float) {
    char words[20];
    bool whole = is_finite(custom) && custom == floorf(custom) && custom >= 0 && custom < 256;
    uint8_t m = whole ? (uint8_t)custom : 255;
    if (!whole || !mode_name_P(m)) {
        if (from_float) float_words(custom, words, sizeof(words));
        else text_format(words, sizeof(words), FSTR("%lu"), (unsigned long)custom);
        say(MAV_SEVERITY_WARNING, FSTR("Mode change refused: unknown mode %s"), words);
        return MAV_RESULT_DENIED;
    }
    char name[12];
    mode_name(m, name, sizeof(name));
    if (m == MODE_AUTO || m == MODE_GUIDED || m == MODE_POSHOLD) {
        say(MAV_SEVERITY_WARNING, FSTR("Mode %s refused: no position source"), name);
        return MAV_RESULT_DENIED;
    }
    if (m != vehicle.mode) {
        vehicle.mode = m;
        say(MAV_SEVERITY_INFO, FSTR("Mode %s"), name);
    }
    return MAV_RESULT_ACCEPTED;
}

}  // namespace

uint8_t mode_request(float base, float custom, float sub, bool from_float) {
    char words[20];
    bool whole = is_finite(base) && base == floorf(base) && base >= 0 && base < 256;
    if (!whole || !((uint8_t)base & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)) {
        if (from_float) float_words(base, words, sizeof(words));
        else text_format(words, sizeof(words), FSTR("%u"), (unsigned)base);
        say(MAV_SEVERITY_WARNING, FSTR("Mode change refused: base mode %s not custom"), words);
        return MAV_RESULT_DENIED;
    }
    if (sub != 0.0f) {  // PX4's encoding: main mode in param2, sub mode in param3
        float_words(sub, words, sizeof(words));
        say(MAV_SEVERITY_WARNING, FSTR("Mode change refused: sub mode %s"), words);
        return MAV_RESULT_DENIED;
    }
    return set_mode(custom, from_float);
}

void command_long(const mavlink_command_long_t &c, uint16_t station, uint32_t now) {
    uint8_t result;
    uint8_t then = NO_REPLY;  // the reply that follows the ACK
    uint16_t msg_id = 0;
    int32_t interval = 0;
    switch (c.command) {
    case MAV_CMD_COMPONENT_ARM_DISARM: result = arm_disarm(c.param1, now); break;
    case MAV_CMD_DO_SET_MODE: result = mode_request(c.param1, c.param2, c.param3, true); break;
    case MAV_CMD_SET_MESSAGE_INTERVAL: result = set_message_interval(c.param1, c.param2); break;
    case MAV_CMD_GET_MESSAGE_INTERVAL: {
        float p = c.param1;
        if (!(is_finite(p) && p >= 0 && p < 1000000.0f && p == floorf(p))) {
            char w[20];
            float_words(p, w, sizeof(w));
            say(MAV_SEVERITY_WARNING, FSTR("Message %s not a message id"), w);
            result = MAV_RESULT_DENIED;
            break;
        }
        result = MAV_RESULT_ACCEPTED;
        then = R_MSG_INTERVAL;
        msg_id = (uint16_t)p;
        interval = message_interval_us((uint32_t)p);
        break;
    }
    case MAV_CMD_DO_SET_RELAY: result = set_relay(c.param1, c.param2); break;
    case MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
        result = MAV_RESULT_ACCEPTED;
        then = R_AUTOPILOT_VERSION;
        break;
    case MAV_CMD_GET_HOME_POSITION:  // MAVProxy asks every 2 s until it has one
        result = MAV_RESULT_ACCEPTED;
        then = R_HOME;
        break;
    case MAV_CMD_REQUEST_MESSAGE: {
        float p = c.param1;
        uint32_t id = (is_finite(p) && p >= 0 && p < 100000.0f && p == floorf(p)) ? (uint32_t)p : 0xFFFFFFFFu;
        if (id == MAVLINK_MSG_ID_AUTOPILOT_VERSION) {
            result = MAV_RESULT_ACCEPTED;
            then = R_AUTOPILOT_VERSION;
        } else if (id == MAVLINK_MSG_ID_HOME_POSITION) {
            result = MAV_RESULT_ACCEPTED;
            then = R_HOME;
        } else if (is_plan_message(id)) {
            result = MAV_RESULT_ACCEPTED;
            then = R_MSG;
            msg_id = (uint16_t)id;
        } else {
            char w[20];
            float_words(p, w, sizeof(w));
            if (id != 0xFFFFFFFFu) text_format(w, sizeof(w), FSTR("%lu"), (unsigned long)id);
            say(MAV_SEVERITY_NOTICE, FSTR("Message %s not available"), w);
            result = MAV_RESULT_UNSUPPORTED;
        }
        break;
    }
    default:
        result = MAV_RESULT_UNSUPPORTED;
        unsupported_command(c.command);
    }
    push_reply(R_ACK, c.command, result, station);
    if (then != NO_REPLY) push_reply(then, msg_id, 0, (uint32_t)interval);
}
