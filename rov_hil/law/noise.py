"""Sensor noise: a random stream per vehicle, CPython's own (random.Random(seed).gauss).

Each vehicle's stream is a record of RNG_DTYPE: the Mersenne Twister's 624 words and
position, and the second Gaussian of the last pair. The words come from random.Random(seed)
itself (seed_stream), and `gauss` is random.Random.gauss to the last bit: the Twister's
tempering, random()'s 53-bit double, and the Box-Muller pair with its cached half. So one
vehicle of a batch draws the noise `hil sim` and firmware_sim draw with the same seed, and
a vehicle's noise is its own whatever the rest of the batch does.

A draw whose value nobody reads (a batch flies the onboard law, which reads a few of a
message's fields) is `skip`ped: the stream advances exactly as the draw advances it, without
the logarithm, root and sines of its pair; a pair's second half is computed only if used.
"""

from __future__ import annotations

import math
import random

import numpy as np

from rov_hil.core.jit import jitable, kernel

_N = 624
_M = 397
_UPPER, _LOWER, _MATRIX = 0x80000000, 0x7FFFFFFF, 0x9908B0DF
RNG_DTYPE = np.dtype([
    ("mt", "u4", _N), ("index", "i8"),
    ("has_next", "b1"),  # a Gaussian is cached: the pair's second half
    ("next_known", "b1"),  # ... its value is next_value; else sin(pair_x2pi) x sqrt(-2 log(1 - pair_u2))
    ("next_value", "f8"), ("pair_x2pi", "f8"), ("pair_u2", "f8"),
])
TWO_PI = 2.0 * math.pi  # random.py's TWOPI (math.tau)


def seed_stream(streams: np.ndarray, j: int, seed: int | None) -> None:
    """Vehicle j's stream starts where random.Random(seed) starts (None: from the OS)."""
    _, internal, gauss_next = random.Random(seed).getstate()
    rec = streams[j]
    rec["mt"] = internal[:_N]
    rec["index"] = internal[_N]
    rec["has_next"] = rec["next_known"] = gauss_next is not None
    rec["next_value"] = 0.0 if gauss_next is None else gauss_next


def streams(seeds) -> np.ndarray:
    """One stream per seed, as a record array (RNG_DTYPE)."""
    out = np.zeros(len(seeds), RNG_DTYPE)
    for j, seed in enumerate(seeds):
        seed_stream(out, j, None if seed is None else int(seed))
    return out


@jitable
def _twist(mt):
    """The next 624 words (mt19937ar.c's three loops: each vectorises)."""
    for k in range(_N - _M):
        y = (mt[k] & _UPPER) | (mt[k + 1] & _LOWER)
        mt[k] = mt[k + _M] ^ (y >> 1) ^ (_MATRIX * (y & 1))
    for k in range(_N - _M, _N - 1):
        y = (mt[k] & _UPPER) | (mt[k + 1] & _LOWER)
        mt[k] = mt[k + (_M - _N)] ^ (y >> 1) ^ (_MATRIX * (y & 1))
    y = (mt[_N - 1] & _UPPER) | (mt[0] & _LOWER)
    mt[_N - 1] = mt[_M - 1] ^ (y >> 1) ^ (_MATRIX * (y & 1))


@jitable
def next_u32(r):
    """The Twister's next tempered 32-bit word (genrand_uint32)."""
    if r.index >= _N:
        _twist(r.mt)
        r.index = 0
    y = r.mt[r.index]
    r.index += 1
    y ^= y >> 11
    y ^= (y << 7) & 0x9D2C5680
    y ^= (y << 15) & 0xEFC60000
    y ^= y >> 18
    return y


@jitable
def uniform(r):
    """random.random(): a double in [0, 1) from two words, 53 bits."""
    a = next_u32(r) >> 5
    b = next_u32(r) >> 6
    return (a * 67108864.0 + b) * (1.0 / 9007199254740992.0)


@jitable
def _new_pair(r):
    """Draw a Box-Muller pair's two uniforms; its second half is left cached (lazily)."""
    x2pi = uniform(r) * TWO_PI
    u2 = uniform(r)
    r.has_next = True
    r.next_known = False
    r.pair_x2pi = x2pi
    r.pair_u2 = u2
    return x2pi, u2


@jitable
def gauss(r, mu, sigma):
    """random.gauss(mu, sigma): Box-Muller, the pair's second half kept for the next call."""
    if r.has_next:
        r.has_next = False
        if r.next_known:
            z = r.next_value
        else:
            z = math.sin(r.pair_x2pi) * math.sqrt(-2.0 * math.log(1.0 - r.pair_u2))
    else:
        x2pi, u2 = _new_pair(r)
        z = math.cos(x2pi) * math.sqrt(-2.0 * math.log(1.0 - u2))
    return mu + z * sigma


@jitable
def draw(r, sigma):
    """One sensor's white noise of standard deviation sigma; nothing drawn when sigma is 0."""
    return gauss(r, 0.0, sigma) if sigma > 0 else 0.0


@jitable
def skip(r, sigma):
    """draw() for a value nobody reads: the stream advances the same, nothing is computed."""
    if sigma > 0:
        if r.has_next:
            r.has_next = False
        else:
            _new_pair(r)


@jitable
def noise(r, sigma, needed):
    """draw() when the value is needed, skip() (and 0) when not."""
    if needed:
        return draw(r, sigma)
    skip(r, sigma)
    return 0.0


@kernel
def draws(s, j, sigma, out):
    """out[k] = draw(stream j, sigma) for every k, in order (Python's view of one stream)."""
    r = s[j]
    for k in range(out.shape[0]):
        out[k] = draw(r, sigma)
    return out


__all__ = ["RNG_DTYPE", "draw", "draws", "gauss", "noise", "seed_stream", "skip", "streams", "uniform"]
