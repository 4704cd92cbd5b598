// The vehicle's state the link commands, and the commands: arming (behind one pre-arm check
// that serves SYS_STATUS's pre-arm bit and the refusal's words), modes, lights, and the
// requests of a connecting ground station (COMMAND_LONG).
#pragma once
#include <stdint.h>

#include "control.h"
#include "mav.h"

struct VehicleState {
    bool armed;
    uint8_t mode;      // ArduSub's custom mode numbers (control.h)
    Pilot pilot;       // the last MANUAL_CONTROL, clamped
    bool lights_req;   // DO_SET_RELAY 0: on while armed and no failsafe
};
extern VehicleState vehicle;

static const Pilot NEUTRAL_PILOT = {0, 0, 500, 0};

// Ready to arm: the active sensor source's checks, then the battery; with report, the first
// failing check is said ("Arm refused: ...").
bool prearm(uint32_t now_ms, bool report);
uint8_t arm(uint32_t now_ms);          // a MAV_RESULT
void disarm(const char *text_P);       // text said only when it was armed (0: none)
// A mode request: accepted only when it names one of this vehicle's modes unambiguously
// (base with the custom-mode flag, an ArduSub mode number, no sub mode); from_float: the
// numbers came as a command's floats (their words as Python prints them).
uint8_t mode_request(float base_mode, float custom_mode, float sub_mode, bool from_float);

const char *mode_name_P(uint8_t mode);  // 0 for a number that is no mode of this vehicle
void mode_name(uint8_t mode, char *out, uint8_t n);

// A COMMAND_LONG (or a COMMAND_INT taken as one) from station (system << 8 | component):
// its COMMAND_ACK goes back to that station.
void command_long(const mavlink_command_long_t &c, uint16_t station, uint32_t now_ms);
