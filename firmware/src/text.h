// printf-style formatting with the format string in flash (snprintf_P on the AVR with the
// float printf of avr-libc, so "%g" reads as Python's f"{v:g}" of firmware_sim).
#pragma once
#include <stdint.h>
void text_format(char *buf, uint8_t n, const char *fmt_P, ...);
// Python's str() of a float, as firmware_sim prints it in its refusals: 7.0, 7.5, nan, 1e+20.
void float_words(float v, char *out, uint8_t n);
