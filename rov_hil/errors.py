"""The one exception type a command turns into a one-line message and a non-zero exit."""


class UserError(Exception):
    """An error the user can fix (bad file, wrong port, bad option); str() is one line."""
