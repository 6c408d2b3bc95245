"""The one exception type for bad user input (flags, config files, corpora).

Commands turn an :class:`InputError` into a single line on stderr and exit code 2. Library code raises
it (it is a ``ValueError``) wherever a caller's argument is out of range; any other exception is a bug.
A configuration's checks name its fields (``epochs: must be ...``) and list them in ``fields``, so a
command can say which of its flags was wrong instead (``--epochs: must be ...``).
"""


class InputError(ValueError):
    """A caller-supplied value is invalid; the message names it and what is allowed.

    Attributes:
      fields: the configuration fields the message names, as written in it (empty: none).
    """

    def __init__(self, message: str, fields: tuple[str, ...] = ()):
        super().__init__(message)
        self.fields = tuple(fields)

    def __reduce__(self):
        """Pickled with its fields (a worker process's error keeps them)."""
        return (type(self), (str(self), self.fields))
