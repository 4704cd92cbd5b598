#include "text.h"
#include "pgm.h"
#include "util.h"

#include <math.h>

void text_format(char *buf, uint8_t n, const char *fmt_P, ...) {
    va_list ap;
    va_start(ap, fmt_P);
    pgm_vsnprintf(buf, n, fmt_P, ap);
    va_end(ap);
}

uint16_t crc16_ccitt(uint16_t crc, const uint8_t *data, uint16_t n) {
    // CRC-16/CCITT-FALSE: poly 0x1021, callers start with 0xFFFF.
    while (n--) {
        crc ^= (uint16_t)(*data++) << 8;
        for (uint8_t i = 0; i < 8; i++) crc = (crc & 0x8000) ? (uint16_t)((crc << 1) ^ 0x1021) : (uint16_t)(crc << 1);
    }
    return crc;
}

void float_words(float v, char *out, uint8_t n) {
    if (isnan(v)) text_format(out, n, FSTR("nan"));
    else if (is_finite(v) && v == floorf(v) && fabsf(v) < 1e15f) text_format(out, n, FSTR("%.1f"), (double)v);
    else text_format(out, n, FSTR("%g"), (double)v);
}
