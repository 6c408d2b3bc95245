"""The one exception type for bad user input (flags, config files, corpora).

Commands turn an :class:`InputError` into a single line on stderr and exit code 2. Library code raises
it (it is a ``ValueError``) wherever a caller's argument is out of range; any other exception is a bug.
"""


class InputError(ValueError):
    """A caller-supplied value is invalid; the message names it and what is allowed."""
