"""`hil keygen FILE`: a new MAVLink 2 signing key for the vehicle and the ground station."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from rov_hil.cli.command import declare
from rov_hil.cli.options import OutputFile
from rov_hil.cli.paths import os_errors
from rov_hil.link.signing import generate_key_file, key_fingerprint


@dataclass(frozen=True)
class KeygenConfig:
    file: Path
    force: bool = False


def register(sub) -> None:
    p = sub.add_parser("keygen", help="make a MAVLink 2 signing key file",
                       description="Write a new random signing key (mode 0600). Give the same file to "
                                   "both ends with --signing-key.")
    p.add_argument("file", type=OutputFile("signing key"), metavar="FILE",
                   help="key file to create (64 hex digits, mode 0600)")
    p.add_argument("--force", action="store_true", help="replace an existing key file")
    declare(p, KeygenConfig, run)


def run(config: KeygenConfig) -> int:
    # rov_hil.cli.main has checked the path: a new file, or --force onto a regular file.
    with os_errors(config.file, "writing the key"):
        key = generate_key_file(config.file)
    print(
        f"signing key {key_fingerprint(key)} -> {config.file} "
        f"(keep it secret; use --signing-key {config.file} on both ends)"
    )
    return 0
