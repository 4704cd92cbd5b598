"""The exceptions a command turns into a one-line message and a non-zero exit.

UserError (exit status 2): something the user can fix (a bad file, a wrong port, an option
that does not apply). Every room's own "this file cannot be used" error derives from it
(VehicleFileError, MissionFileError, SpecError, MappingError), so `hil` reports them all
the same way. RunFailure (exit status 1): the command started and something broke while it
ran (the emulated firmware died, the port went away for good).
"""


class UserError(Exception):
    """An error the user can fix (bad file, wrong port, bad option); str() is one line."""


class RunFailure(Exception):
    """Something broke while the command ran (exit status 1); str() is one line."""
