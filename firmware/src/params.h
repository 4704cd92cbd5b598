// The parameter table, generated from the vehicle's table (rov_hil/core/parameters.toml,
// which the emulated firmware reads too): names, defaults, ranges, MAVLink types; values
// stored in EEPROM with a version and a CRC. Read-only figures and the relay counters are
// computed on request.
#pragma once
#include <stdint.h>

#include "params_table.h"  // generated from rov_hil/core/parameters.toml (build/gen)

enum { PARAM_NAME_LEN = 16 };

// Board figures behind the read-only parameters and the counters (set by the vehicle).
float param_dynamic(uint8_t id);

// Loads the stored values: 0 = loaded, 1 = blank or bad (defaults loaded).
uint8_t params_load();
void params_defaults();
float param_get(uint8_t id);
uint8_t param_type(uint8_t id);  // its MAV_PARAM_TYPE
int8_t param_find(const char *name, uint8_t len);  // name not necessarily NUL-terminated
void param_name(uint8_t id, char out[PARAM_NAME_LEN + 1]);
// Validates and sets; false with the refusal text in why (<= 50 chars) when refused.
bool param_set(uint8_t id, float value, char *why, uint8_t why_len);
extern float g_param[P_N_STORED];  // direct reads by the logic (hot path)
