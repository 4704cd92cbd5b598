// The control tick and the outputs: failsafes, the mode's law or the pilot's mix, the relay
// bank within its switching budget, and the contact sequencer that drives the pins.
#pragma once
#include <stdint.h>

#include "control.h"
#include "failsafe.h"
#include "relays.h"

// The mode laws' demands, held between attitude samples.
struct HeldDemands {
    bool valid;
    uint8_t mode;
    uint32_t ms;
    uint32_t samples;  // navigation.attitude_samples when computed
    float d[3];
};

struct Flight {
    Autopilot autopilot;
    Failsafes fs;
    RelayBank bank;
    Contacts contacts;
    HeldDemands held;
    bool save_at_rest;  // save the relay counters once every contact is open (after a disarm)
};
extern Flight flight;

void flight_pins_off();                 // at boot, before anything else
void flight_setup();                    // after the parameters: the relay bank, the laws, the failsafes
void flight_armed(uint32_t now_ms);     // hold the heading and depth of the moment of arming
void flight_disarmed(uint32_t now_ms);  // every level off, ENABLE dropped now
// Failsafe events, said; a pilot failsafe neutralises the input, a failsafe disarms.
void flight_events(const FsEvent *ev, uint8_t n);
bool task_control(uint32_t now_us);
