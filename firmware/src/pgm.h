// Flash-resident constants: PROGMEM on the AVR (8 KB of RAM cannot hold every string and
// table), plain memory on the host so the same logic builds and is tested with g++.
#pragma once
#include <stdint.h>
#include <string.h>
#include <stdio.h>
#include <stdarg.h>

#if defined(__AVR__)
#include <avr/pgmspace.h>
#define FSTR(s) PSTR(s)
#define pgm_float(p) pgm_read_float(p)
#define pgm_u8(p) pgm_read_byte(p)
#define pgm_u16(p) pgm_read_word(p)
#define pgm_u32(p) pgm_read_dword(p)
#define pgm_vsnprintf vsnprintf_P
#define pgm_strncmp strncmp_P
#define pgm_strlen strlen_P
#define pgm_memcpy memcpy_P
#else
#define PROGMEM
#define FSTR(s) (s)
#define pgm_float(p) (*(const float *)(p))
#define pgm_u8(p) (*(const uint8_t *)(p))
#define pgm_u16(p) (*(const uint16_t *)(p))
#define pgm_u32(p) (*(const uint32_t *)(p))
#define pgm_vsnprintf vsnprintf
#define pgm_strncmp strncmp
#define pgm_strlen strlen
#define pgm_memcpy memcpy
#endif
