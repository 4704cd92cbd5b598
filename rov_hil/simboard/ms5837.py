"""MS5837-30BA maths of the datasheet in Python: the PROM's CRC-4 and the first- and
second-order compensation. The tests read the emulated part's PROM and conversions over
the emulated bus and check them with this independent copy of the datasheet's recipe."""

from __future__ import annotations


def crc4(prom: list[int]) -> int:
    """CRC-4 over words C0 (without its CRC nibble) .. C6 and a zero C7."""
    words = [prom[0] & 0x0FFF] + list(prom[1:7]) + [0]
    rem = 0
    for i in range(16):
        rem ^= (words[i >> 1] & 0xFF) if i & 1 else (words[i >> 1] >> 8)
        for _ in range(8):
            rem = ((rem << 1) ^ 0x3000) & 0xFFFF if rem & 0x8000 else (rem << 1) & 0xFFFF
    return (rem >> 12) & 0xF


def _div(a: int, b: int) -> int:
    """C's integer division (truncates toward zero), as the datasheet's code does."""
    q = abs(a) // abs(b)
    return q if (a >= 0) == (b > 0) else -q


def compensate(prom: list[int], d1: int, d2: int) -> tuple[float, float]:
    """(pressure [mbar], temperature [degC]) from the raw conversions D1, D2."""
    c = prom
    dt = d2 - c[5] * 256
    temp = 2000 + _div(dt * c[6], 8388608)
    off = c[2] * 65536 + _div(c[4] * dt, 128)
    sens = c[1] * 32768 + _div(c[3] * dt, 256)
    if temp < 2000:
        ti = _div(3 * dt * dt, 8589934592)
        offi = _div(3 * (temp - 2000) ** 2, 2)
        sensi = _div(5 * (temp - 2000) ** 2, 8)
        if temp < -1500:
            offi += 7 * (temp + 1500) ** 2
            sensi += 4 * (temp + 1500) ** 2
    else:
        ti = _div(2 * dt * dt, 137438953472)
        offi = _div((temp - 2000) ** 2, 16)
        sensi = 0
    off2, sens2 = off - offi, sens - sensi
    p = _div(_div(d1 * sens2, 2097152) - off2, 8192)
    return p / 10.0, (temp - ti) / 100.0
