// SHA-256 for the generated MAVLink library's signing, in its API (mavlink_sha256.h lets an
// implementation provide its own: HAVE_MAVLINK_SHA256). The library's own is portable C
// whose 32-bit rotations become shift loops on the AVR (168 000 cycles a block); here every
// rotation is a byte permutation plus at most three one-bit rotations, and the round
// constants stay in flash. The signature check itself (signature before timestamp) is still
// the library's mavlink_signature_check.
#pragma once
#include <stdint.h>
#include <string.h>

#define HAVE_MAVLINK_SHA256

typedef struct {
    union {
        unsigned char save_bytes[64];
        uint32_t save_u32[16];
    } u;
    uint32_t counter[8];
    uint32_t sz;  // bytes so far
} mavlink_sha256_ctx;

// One 64-byte block (big-endian words) into the state.
void sha256_block(uint32_t state[8], const unsigned char block[64]);

static inline void mavlink_sha256_init(mavlink_sha256_ctx *m) {
    static const uint32_t H0[8] = {0x6a09e667, 0xbb67ae85, 0x3c6ef372, 0xa54ff53a,
                                   0x510e527f, 0x9b05688c, 0x1f83d9ab, 0x5be0cd19};
    memcpy(m->counter, H0, sizeof(H0));
    m->sz = 0;
}

static inline void mavlink_sha256_update(mavlink_sha256_ctx *m, const void *v, uint32_t len) {
    const unsigned char *p = (const unsigned char *)v;
    uint32_t offset = m->sz % 64;
    m->sz += len;
    while (len > 0) {
        uint32_t l = 64 - offset;
        if (len < l) l = len;
        memcpy(m->u.save_bytes + offset, p, l);
        offset += l;
        p += l;
        len -= l;
        if (offset == 64) {
            sha256_block(m->counter, m->u.save_bytes);
            offset = 0;
        }
    }
}

// The whole digest (32 bytes, big-endian); padding as FIPS 180-4.
static inline void sha256_final(mavlink_sha256_ctx *m, uint8_t out[32]) {
    uint32_t bit_length = m->sz * 8;
    unsigned offset = m->sz % 64;
    m->u.save_bytes[offset++] = 0x80;
    if (offset > 56) {
        memset(&m->u.save_bytes[offset], 0, 64 - offset);
        sha256_block(m->counter, m->u.save_bytes);
        offset = 0;
    }
    memset(&m->u.save_bytes[offset], 0, 60 - offset);
    m->u.save_bytes[60] = (uint8_t)(bit_length >> 24);
    m->u.save_bytes[61] = (uint8_t)(bit_length >> 16);
    m->u.save_bytes[62] = (uint8_t)(bit_length >> 8);
    m->u.save_bytes[63] = (uint8_t)bit_length;
    sha256_block(m->counter, m->u.save_bytes);
    for (uint8_t i = 0; i < 8; i++) {
        out[4 * i] = (uint8_t)(m->counter[i] >> 24);
        out[4 * i + 1] = (uint8_t)(m->counter[i] >> 16);
        out[4 * i + 2] = (uint8_t)(m->counter[i] >> 8);
        out[4 * i + 3] = (uint8_t)m->counter[i];
    }
}

// What MAVLink signing uses: the first 48 bits of the digest.
static inline void mavlink_sha256_final_48(mavlink_sha256_ctx *m, uint8_t result[6]) {
    uint8_t full[32];
    sha256_final(m, full);
    memcpy(result, full, 6);
}
