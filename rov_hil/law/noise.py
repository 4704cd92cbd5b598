"""Sensor noise: a random stream per vehicle, CPython's own (random.Random(seed).gauss).

Each vehicle's stream is a record of RNG_DTYPE: the Mersenne Twister's 624 words and
position, and the second Gaussian of the last pair. The words come from random.Random(seed)
itself (seed_stream), and `gauss` is random.Random.gauss to the last bit: the Twister's
tempering, random()'s 53-bit double, and the Box-Muller pair with its cached half. So one
vehicle of a batch draws the noise `hil sim` and firmware_sim draw with the same seed, and
a vehicle's noise is its own whatever the rest of the batch does.
"""

from __future__ import annotations

import math
import random

import numpy as np

from rov_hil.core.jit import jitable, kernel

_N = 624
_M = 397
RNG_DTYPE = np.dtype([("mt", "u4", _N), ("index", "i8"), ("gauss_next", "f8"), ("has_gauss_next", "b1")])
TWO_PI = 2.0 * math.pi  # random.py's TWOPI (math.tau)


def seed_stream(streams: np.ndarray, j: int, seed: int | None) -> None:
    """Vehicle j's stream starts where random.Random(seed) starts (None: from the OS)."""
    _, internal, gauss_next = random.Random(seed).getstate()
    rec = streams[j]
    rec["mt"] = internal[:_N]
    rec["index"] = internal[_N]
    rec["gauss_next"] = 0.0 if gauss_next is None else gauss_next
    rec["has_gauss_next"] = gauss_next is not None


def streams(seeds) -> np.ndarray:
    """One stream per seed, as a record array (RNG_DTYPE)."""
    out = np.zeros(len(seeds), RNG_DTYPE).view(np.recarray)
    for j, seed in enumerate(seeds):
        seed_stream(out, j, None if seed is None else int(seed))
    return out


@jitable
def _twist(mt):
    for k in range(_N):
        y = (mt[k] & 0x80000000) | (mt[(k + 1) % _N] & 0x7FFFFFFF)
        mag = 0x9908B0DF if y & 1 else 0
        mt[k] = mt[(k + _M) % _N] ^ (y >> 1) ^ mag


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
def gauss(r, mu, sigma):
    """random.gauss(mu, sigma): Box-Muller, the pair's second half kept for the next call."""
    if r.has_gauss_next:
        z = r.gauss_next
        r.has_gauss_next = False
    else:
        x2pi = uniform(r) * TWO_PI
        g2rad = math.sqrt(-2.0 * math.log(1.0 - uniform(r)))
        z = math.cos(x2pi) * g2rad
        r.gauss_next = math.sin(x2pi) * g2rad
        r.has_gauss_next = True
    return mu + z * sigma


@jitable
def draw(r, sigma):
    """One sensor's white noise of standard deviation sigma; nothing drawn when sigma is 0."""
    return gauss(r, 0.0, sigma) if sigma > 0 else 0.0


@kernel
def draws(s, j, sigma, out):
    """out[k] = draw(stream j, sigma) for every k, in order (Python's view of one stream)."""
    r = s[j]
    for k in range(out.shape[0]):
        out[k] = draw(r, sigma)
    return out


__all__ = ["RNG_DTYPE", "draw", "draws", "gauss", "seed_stream", "streams", "uniform"]
