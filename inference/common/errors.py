"""Errors a user can cause, each with a one-line message that names the file or field at fault.

The CLI prints ``stairloc: error: <message>`` for these and exits with status 2, never a
traceback; anything else is a bug and keeps its traceback.
"""


class StairlocError(Exception):
    """Base class of user-facing errors (bad input, bad files, bad configuration)."""


class InputError(StairlocError):
    """An input file or argument is missing, unreadable or has the wrong shape, dtype or value."""


class ConfigError(StairlocError):
    """A configuration file or field is invalid."""


class ModelFormatError(StairlocError):
    """A model file is not of the expected kind (wrong format, inputs, outputs or weights)."""
