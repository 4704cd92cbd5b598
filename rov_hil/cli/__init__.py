"""The `hil` sub-commands, one module each with register(subparsers) (main lists them): the
only room that wires the others together (it may import every room). Each command declares a
frozen config and its rules (command.py) with the argument types of options.py; paths.py holds
the one rule for every output; main.py runs them, and every error reaches the user as one line.
"""
