"""EEPROM images of the reference board (4 KB, firmware/INTERFACE.md "EEPROM layout").

The emulated board keeps its EEPROM in a file (simboard --eeprom FILE), loaded at power-on
and written back at exit, as the chip keeps it across power cycles. A board "already set
up with a signing key" is an image with the key record at 0x200, exactly what the firmware
itself stores after a SETUP_SIGNING.
"""

from __future__ import annotations

import struct
from pathlib import Path

from rov_hil.errors import UserError
from rov_hil.files import write_atomic

EEPROM_BYTES = 4096
SIGNING_ADDR = 0x200
SIGNING_MAGIC = b"\x53\x4b"


def crc16_ccitt(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF), the firmware's record check."""
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def signing_record(key: bytes, timestamp: int = 0) -> bytes:
    """magic, 32-byte key, u64 timestamp (10 us since 2015), CRC-16, little-endian as the AVR stores it."""
    if len(key) != 32:
        raise ValueError(f"a MAVLink 2 signing key is 32 bytes, got {len(key)}")
    body = SIGNING_MAGIC + bytes(key) + struct.pack("<Q", timestamp)
    return body + struct.pack("<H", crc16_ccitt(body))


def blank() -> bytearray:
    return bytearray(b"\xff" * EEPROM_BYTES)


def write_image(path: Path, *, signing_key: bytes | None = None, base: bytes | None = None) -> Path:
    """An EEPROM file: `base` (or erased) with the signing record put in when a key is given."""
    image = bytearray(base) if base is not None else blank()
    if len(image) != EEPROM_BYTES:
        raise UserError(f"{path}: not an EEPROM image ({len(image)} bytes; an ATmega2560's is {EEPROM_BYTES})")
    if signing_key is not None:
        rec = signing_record(signing_key)
        image[SIGNING_ADDR:SIGNING_ADDR + len(rec)] = rec
    return write_atomic(path, bytes(image))
