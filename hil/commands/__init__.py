"""Sub-commands of `hil`; each module has register(subparsers)."""
