// MAVLink 2 signing on the receiving side: the key set by SETUP_SIGNING and kept in EEPROM
// (records.h), the library's verification on the parser, and the words for what it refused
// ("Signing refused 3: unsigned COMMAND_LONG", at most once a second). The board verifies
// but does not sign what it sends (INTERFACE.md).
#pragma once
#include <stdint.h>

#include "mav.h"

void signing_load();  // at boot: the stored key, if any, turns verification on
bool signing_on();
void signing_setup_msg(const mavlink_setup_signing_t &s);
void signing_note_reject(const mavlink_message_t &m);
void signing_tick();                  // every 100 ms: the signing clock moves on
void signing_announce(uint32_t now_ms);  // what was refused since the last note, once a second
void signing_save_timestamp();         // at disarm: the timestamp survives a power cycle
