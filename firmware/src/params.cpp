#include "params.h"
#include "pgm.h"
#include "storage.h"
#include "text.h"
#include "util.h"
#include <math.h>
#include <stddef.h>

enum { PF_INT = 1, PF_RO = 2 };

struct ParamDef {
    char name[PARAM_NAME_LEN + 1];
    float def, lo, hi;
    uint8_t type;  // MAV_PARAM_TYPE
    uint8_t flags;
};

static const ParamDef PARAMS[P_COUNT] PROGMEM = {PARAM_TABLE_ROWS};

// The EEPROM image is the live store: values are read from it directly.
struct __attribute__((packed)) ParamImage {
    uint8_t magic[2];
    uint8_t version;
    uint8_t count;
    float v[P_N_STORED];
    uint16_t crc;
};
static ParamImage img;
float g_param[P_N_STORED];

static uint16_t image_crc() { return crc16_ccitt(0xFFFF, (const uint8_t *)&img, offsetof(ParamImage, crc)); }

static void save() {
    for (uint8_t i = 0; i < P_N_STORED; i++) img.v[i] = g_param[i];
    img.magic[0] = 0x52;
    img.magic[1] = 0x56;
    img.version = PARAM_TABLE_VERSION;
    img.count = P_N_STORED;
    img.crc = image_crc();
    storage_queue(EE_PARAMS, &img, sizeof(img));
}

void params_defaults() {
    for (uint8_t i = 0; i < P_N_STORED; i++) g_param[i] = pgm_float(&PARAMS[i].def);
}

static bool in_range(uint8_t i, float v) {
    return is_finite(v) && v >= pgm_float(&PARAMS[i].lo) && v <= pgm_float(&PARAMS[i].hi) &&
           (!(pgm_u8(&PARAMS[i].flags) & PF_INT) || v == roundf(v));
}

uint8_t params_load() {
    params_defaults();
    storage_read(EE_PARAMS, &img, sizeof(img));
    bool ok = img.magic[0] == 0x52 && img.magic[1] == 0x56 && img.version == PARAM_TABLE_VERSION &&
              img.count == P_N_STORED && img.crc == image_crc();
    if (ok) {
        for (uint8_t i = 0; i < P_N_STORED; i++)
            if (in_range(i, img.v[i])) g_param[i] = img.v[i];
        if (g_param[P_RELAY_OFF_THR] > g_param[P_RELAY_ON_THR]) {
            g_param[P_RELAY_ON_THR] = pgm_float(&PARAMS[P_RELAY_ON_THR].def);
            g_param[P_RELAY_OFF_THR] = pgm_float(&PARAMS[P_RELAY_OFF_THR].def);
        }
    }
    if (ok) {
        for (uint8_t i = 0; i < P_N_STORED; i++) img.v[i] = g_param[i];
    } else {
        save();  // a blank or bad EEPROM gets the defaults, so the next boot loads them
    }
    return ok ? 0 : 1;
}

uint8_t param_type(uint8_t id) { return pgm_u8(&PARAMS[id].type); }

float param_get(uint8_t id) {
    if (id < P_N_STORED) return g_param[id];
    return param_dynamic(id);
}

int8_t param_find(const char *name, uint8_t len) {
    uint8_t n = 0;
    while (n < len && n < PARAM_NAME_LEN && name[n]) n++;
    for (uint8_t i = 0; i < P_COUNT; i++) {
        if (pgm_strncmp(name, PARAMS[i].name, n) == 0 && pgm_u8(&PARAMS[i].name[n]) == 0) return (int8_t)i;
    }
    return -1;
}

void param_name(uint8_t id, char out[PARAM_NAME_LEN + 1]) {
    pgm_memcpy(out, PARAMS[id].name, PARAM_NAME_LEN + 1);
    out[PARAM_NAME_LEN] = 0;
}

bool param_set(uint8_t id, float v, char *why, uint8_t n) {
    char name[PARAM_NAME_LEN + 1];
    param_name(id, name);
    uint8_t flags = pgm_u8(&PARAMS[id].flags);
    if (flags & PF_RO) {  // first, as firmware_sim: the board's own figures and counters
        text_format(why, n, FSTR("%s refused: read-only"), name);
        return false;
    }
    if (isnan(v)) {  // Python's str(nan) has no sign; C's %g may print "-nan"
        text_format(why, n, FSTR("%s=nan refused: not finite"), name);
        return false;
    }
    if (!is_finite(v)) {
        text_format(why, n, FSTR("%s=%g refused: not finite"), name, (double)v);
        return false;
    }
    float lo = pgm_float(&PARAMS[id].lo), hi = pgm_float(&PARAMS[id].hi);
    if (!(v >= lo && v <= hi)) {
        text_format(why, n, FSTR("%s=%g refused: range %g..%g"), name, (double)v, (double)lo, (double)hi);
        return false;
    }
    if ((flags & PF_INT) && v != roundf(v)) {
        text_format(why, n, FSTR("%s=%g refused: not whole"), name, (double)v);
        return false;
    }
    if (id == P_RELAY_OFF_THR && v > g_param[P_RELAY_ON_THR]) {
        text_format(why, n, FSTR("RELAY_OFF_THR=%g refused: > RELAY_ON_THR %g"), (double)v,
                    (double)g_param[P_RELAY_ON_THR]);
        return false;
    }
    if (id == P_RELAY_ON_THR && v < g_param[P_RELAY_OFF_THR]) {
        text_format(why, n, FSTR("RELAY_ON_THR=%g refused: < RELAY_OFF_THR %g"), (double)v,
                    (double)g_param[P_RELAY_OFF_THR]);
        return false;
    }
    g_param[id] = v;
    save();
    return true;
}
