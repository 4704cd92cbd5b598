// The parameter table: names, defaults and ranges of rov_hil/firmware_sim/params.py (relay,
// failsafe and control parameters), then the board's own; values stored in EEPROM with a
// version and a CRC. Read-only figures and the relay counters are computed on request.
#pragma once
#include <stdint.h>

enum ParamId {
    P_FS_GCS_ENABLE, P_FS_GCS_TIMEOUT, P_FS_PILOT_INPUT, P_FS_PILOT_TIMEOUT,
    P_RELAY_MODE, P_RELAY_DWELL_S, P_RELAY_ON_THR, P_RELAY_OFF_THR, P_RELAY_CYCLE_S,
    P_DEPTH_KP, P_DEPTH_KI, P_DEPTH_KD, P_DEPTH_BAND_M, P_DEPTH_DEADZONE,
    P_HDG_KP, P_HDG_KI, P_HDG_KD, P_HDG_BAND_RAD, P_HDG_DEADZONE, P_SURFACE_DEPTH_M,
    P_STEER_TIMED, P_STEER_BAND_RAD, P_STEER_LEAD_S, P_STEER_GAP_S, P_STEER_SURGE_CYC, P_STEER_TURN_RAD,
    P_PIVOT_TURN_RAD,
    P_AHRS_TAU_S, P_AHRS_DECL_DEG,
    P_BATT_DIV_RATIO, P_BATT_VREF_V, P_BATT_ARM_V,
    P_COMPASS_OFS_X, P_COMPASS_OFS_Y, P_COMPASS_OFS_Z,
    P_N_STORED,  // parameters above live in EEPROM (0x000)
    P_RLY_OPS_P_EN = P_N_STORED, P_RLY_OPS_P_REV, P_RLY_OPS_S_EN, P_RLY_OPS_S_REV, P_RLY_OPS_V_EN,
    P_RLY_OPS_V_REV,
    P_LOOP_MAX_US, P_LOOP_IDLE_PCT, P_STACK_FREE_B, P_RESET_CAUSE,
    P_COUNT
};

enum { PARAM_TABLE_VERSION = 3, PARAM_NAME_LEN = 16 };  // a new table loads the defaults

// Board figures behind the read-only parameters and the counters (set by the vehicle).
float param_dynamic(uint8_t id);

// Loads the stored values: 0 = loaded, 1 = blank or bad (defaults loaded).
uint8_t params_load();
void params_defaults();
float param_get(uint8_t id);
int8_t param_find(const char *name, uint8_t len);  // name not necessarily NUL-terminated
void param_name(uint8_t id, char out[PARAM_NAME_LEN + 1]);
// Validates and sets; false with the refusal text in why (<= 50 chars) when refused.
bool param_set(uint8_t id, float value, char *why, uint8_t why_len);
extern float g_param[P_N_STORED];  // direct reads by the logic (hot path)
