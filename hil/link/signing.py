"""MAVLink 2 signing keys: generate, store and load (the secret never goes in a log)."""

from __future__ import annotations

import os
import secrets
from pathlib import Path

from hil.errors import UserError

KEY_BYTES = 32


def generate_key_file(path: str | Path, *, overwrite: bool = False) -> bytes:
    """Write a new random 32-byte key as 64 hex digits, readable by the owner only."""
    path = Path(path)
    if path.exists() and not overwrite:
        raise UserError(f"{path} already exists; refusing to replace a key (use --force)")
    key = secrets.token_bytes(KEY_BYTES)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(key.hex() + "\n")
    os.chmod(path, 0o600)
    return key


def load_key_file(path: str | Path) -> bytes:
    """Read a key file written by `hil keygen`; one-line UserError when it is not one."""
    path = Path(path)
    try:
        text = path.read_text(encoding="ascii").strip()
    except FileNotFoundError:
        raise UserError(f"{path}: no such signing key file (make one with: hil keygen {path})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: cannot read signing key ({exc})") from None
    try:
        key = bytes.fromhex(text)
    except ValueError:
        raise UserError(f"{path}: a signing key file holds 64 hex digits") from None
    if len(key) != KEY_BYTES:
        raise UserError(f"{path}: a signing key is {KEY_BYTES} bytes (64 hex digits), this has {len(key)}")
    return key


def key_fingerprint(key: bytes) -> str:
    """A short, non-secret name for a key, for status lines and logs."""
    import hashlib

    return hashlib.sha256(b"rov-hil fingerprint" + key).hexdigest()[:8]
