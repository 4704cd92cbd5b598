"""`hil keygen FILE`: a new MAVLink 2 signing key for the vehicle and the ground station."""

from __future__ import annotations

import argparse
import sys

from rov_hil.cli.paths import OutputFile, os_errors
from rov_hil.errors import UserError
from rov_hil.link.signing import generate_key_file, key_fingerprint


def register(sub) -> None:
    p = sub.add_parser("keygen", help="make a MAVLink 2 signing key file",
                       description="Write a new random signing key (mode 0600). Give the same file to "
                                   "both ends with --signing-key.")
    p.add_argument("file", type=OutputFile("signing key"), metavar="FILE",
                   help="key file to create (64 hex digits, mode 0600)")
    p.add_argument("--force", action="store_true", help="replace an existing key file")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    try:
        with os_errors(args.file, "writing the key"):
            key = generate_key_file(args.file, overwrite=args.force)
    except UserError as exc:
        print(f"hil keygen: {exc}", file=sys.stderr)
        return 2
    print(
        f"signing key {key_fingerprint(key)} -> {args.file} "
        f"(keep it secret; use --signing-key {args.file} on both ends)"
    )
    return 0
