"""The `hil` sub-commands, one module each with register(subparsers): the only room that
wires the others together (it may import every room). Errors reach the user as one line.
"""
