"""MAVLink 2 signing keys: generate, store and load (the secret never goes in a log)."""

from __future__ import annotations

import secrets
from pathlib import Path

from rov_hil.errors import UserError
from rov_hil.files import write_atomic

KEY_BYTES = 32


def generate_key_file(path: str | Path) -> bytes:
    """Write a new random 32-byte key as 64 hex digits on one line, readable by the owner only.

    Whether an existing key may be replaced is the caller's to decide (`hil keygen --force`);
    only a regular file is ever replaced, whole (rov_hil.files.write_atomic)."""
    key = secrets.token_bytes(KEY_BYTES)
    write_atomic(path, key.hex() + "\n", mode=0o600)
    return key


def load_key_file(path: str | Path) -> bytes:
    """The 32-byte key of a key file: 64 hex digits (what `hil keygen` writes, one line), or
    exactly 32 raw bytes (a key made elsewhere, e.g. `head -c 32 /dev/urandom`). Anything
    else is a one-line UserError naming the file."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise UserError(f"{path}: no such signing key file (make one with: hil keygen {path})") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read signing key ({exc.strerror})") from None
    try:
        text = raw.decode("ascii").strip()
    except UnicodeDecodeError:
        text = None
    if text is not None and len(text) == 2 * KEY_BYTES:
        try:
            return bytes.fromhex(text)
        except ValueError:
            pass
    if len(raw) == KEY_BYTES:
        return raw
    raise UserError(f"{path}: not a signing key: a key file holds 64 hex digits (hil keygen) or exactly "
                    f"{KEY_BYTES} raw bytes; this one has {len(raw)} bytes")


def key_fingerprint(key: bytes) -> str:
    """A short, non-secret name for a key, for status lines and logs."""
    import hashlib

    return hashlib.sha256(b"rov-hil fingerprint" + key).hexdigest()[:8]
