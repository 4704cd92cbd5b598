#include "sha256.h"
#include "pgm.h"

namespace {

static const uint32_t K[64] PROGMEM = {
    0x428a2f98, 0x71374491, 0xb5c0fbcf, 0xe9b5dba5, 0x3956c25b, 0x59f111f1, 0x923f82a4, 0xab1c5ed5,
    0xd807aa98, 0x12835b01, 0x243185be, 0x550c7dc3, 0x72be5d74, 0x80deb1fe, 0x9bdc06a7, 0xc19bf174,
    0xe49b69c1, 0xefbe4786, 0x0fc19dc6, 0x240ca1cc, 0x2de92c6f, 0x4a7484aa, 0x5cb0a9dc, 0x76f988da,
    0x983e5152, 0xa831c66d, 0xb00327c8, 0xbf597fc7, 0xc6e00bf3, 0xd5a79147, 0x06ca6351, 0x14292967,
    0x27b70a85, 0x2e1b2138, 0x4d2c6dfc, 0x53380d13, 0x650a7354, 0x766a0abb, 0x81c2c92e, 0x92722c85,
    0xa2bfe8a1, 0xa81a664b, 0xc24b8b70, 0xc76c51a3, 0xd192e819, 0xd6990624, 0xf40e3585, 0x106aa070,
    0x19a4c116, 0x1e376c08, 0x2748774c, 0x34b0bcb5, 0x391c0cb3, 0x4ed8aa4a, 0x5b9cca4f, 0x682e6ff3,
    0x748f82ee, 0x78a5636f, 0x84c87814, 0x8cc70208, 0x90befffa, 0xa4506ceb, 0xbef9a3f7, 0xc67178f2,
};

// Rotations of a 32-bit word as byte moves (little-endian targets: the AVR, x86) and single
// bit rotations, which avr-gcc turns into a few instructions instead of shift loops.
union Word {
    uint32_t w;
    uint8_t b[4];
};

inline uint32_t rotr8(uint32_t x) {
    Word i, o;
    i.w = x;
    o.b[0] = i.b[1]; o.b[1] = i.b[2]; o.b[2] = i.b[3]; o.b[3] = i.b[0];
    return o.w;
}
inline uint32_t rotr16(uint32_t x) {
    Word i, o;
    i.w = x;
    o.b[0] = i.b[2]; o.b[1] = i.b[3]; o.b[2] = i.b[0]; o.b[3] = i.b[1];
    return o.w;
}
inline uint32_t rotr24(uint32_t x) {
    Word i, o;
    i.w = x;
    o.b[0] = i.b[3]; o.b[1] = i.b[0]; o.b[2] = i.b[1]; o.b[3] = i.b[2];
    return o.w;
}
inline uint32_t shr8(uint32_t x) {
    Word i, o;
    i.w = x;
    o.b[0] = i.b[1]; o.b[1] = i.b[2]; o.b[2] = i.b[3]; o.b[3] = 0;
    return o.w;
}
inline uint32_t rotr1(uint32_t x) {
    uint32_t r = x >> 1;
    if (x & 1) r |= 0x80000000UL;
    return r;
}
inline uint32_t rotl1(uint32_t x) {
    uint32_t r = x << 1;
    if (x & 0x80000000UL) r |= 1;
    return r;
}

inline uint32_t Sigma0(uint32_t a) {  // ROTR 2 ^ ROTR 13 ^ ROTR 22
    uint32_t r2 = rotr1(rotr1(a));
    uint32_t r13 = rotl1(rotl1(rotl1(rotr16(a))));
    uint32_t r22 = rotl1(rotl1(rotr24(a)));
    return r2 ^ r13 ^ r22;
}
inline uint32_t Sigma1(uint32_t e) {  // ROTR 6 ^ ROTR 11 ^ ROTR 25
    uint32_t r8 = rotr8(e);
    uint32_t r6 = rotl1(rotl1(r8));
    uint32_t r11 = rotr1(rotr1(rotr1(r8)));
    uint32_t r25 = rotr1(rotr24(e));
    return r6 ^ r11 ^ r25;
}
inline uint32_t sigma0(uint32_t x) {  // ROTR 7 ^ ROTR 18 ^ SHR 3
    uint32_t r7 = rotl1(rotr8(x));
    uint32_t r18 = rotr1(rotr1(rotr16(x)));
    return r7 ^ r18 ^ (x >> 1 >> 1 >> 1);
}
inline uint32_t sigma1(uint32_t x) {  // ROTR 17 ^ ROTR 19 ^ SHR 10
    uint32_t r17 = rotr1(rotr16(x));
    uint32_t r19 = rotr1(rotr1(r17));
    return r17 ^ r19 ^ (shr8(x) >> 1 >> 1);
}

}  // namespace

void sha256_block(uint32_t state[8], const unsigned char block[64]) {
    uint32_t w[16];
    for (uint8_t i = 0; i < 16; i++) {
        Word v;
        v.b[3] = block[4 * i];
        v.b[2] = block[4 * i + 1];
        v.b[1] = block[4 * i + 2];
        v.b[0] = block[4 * i + 3];
        w[i] = v.w;
    }
    uint32_t a = state[0], b = state[1], c = state[2], d = state[3];
    uint32_t e = state[4], f = state[5], g = state[6], h = state[7];
    for (uint8_t i = 0; i < 64; i++) {
        uint32_t data;
        if (i < 16) {
            data = w[i];
        } else {
            data = sigma1(w[(i - 2) & 15]) + w[(i - 7) & 15] + sigma0(w[(i - 15) & 15]) + w[i & 15];
            w[i & 15] = data;
        }
        uint32_t t1 = h + Sigma1(e) + (g ^ (e & (f ^ g))) + pgm_u32(&K[i]) + data;
        uint32_t t2 = Sigma0(a) + ((a & b) | (c & (a | b)));
        h = g;
        g = f;
        f = e;
        e = d + t1;
        d = c;
        c = b;
        b = a;
        a = t1 + t2;
    }
    state[0] += a; state[1] += b; state[2] += c; state[3] += d;
    state[4] += e; state[5] += f; state[6] += g; state[7] += h;
}
