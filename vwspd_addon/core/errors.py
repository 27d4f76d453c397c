"""The one exception type the user is meant to read."""


class InputError(ValueError):
    """Bad input the user can fix. The message is one line: what is wrong, and what to do."""
