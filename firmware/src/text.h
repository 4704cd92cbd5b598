// printf-style formatting with the format string in flash (snprintf_P on the AVR with the
// float printf of avr-libc, so "%g" reads as Python's f"{v:g}" of firmware_sim).
#pragma once
#include <stdint.h>
void text_format(char *buf, uint8_t n, const char *fmt_P, ...);
