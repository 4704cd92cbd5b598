// What the board does with each message it receives (after the parser and the signature
// check): the ground station's heartbeat and the pilot's input feed the failsafes; commands,
// modes, parameters, HIL samples, the mission microservice and SETUP_SIGNING go to their
// handlers. Everything the link can bring is validated by its handler; nothing it brings can
// block, allocate or reach the relays except through the relay logic and the contact sequencer.
#pragma once
#include <stdint.h>

#include "mav.h"

void gcs_handle(const mavlink_message_t &m, uint32_t now_ms);
