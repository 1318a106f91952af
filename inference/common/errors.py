"""Errors a user can cause, each with a one-line message that names the file or field at fault.

The CLI prints ``stairloc: error: <message>`` for these and exits with status 2, never a
traceback; anything else is a bug and keeps its traceback.
"""


class StairlocError(Exception):
    """Base class of user-facing errors (bad input, bad files, bad configuration).

    ``option``: the library parameter at fault (``depth_scale``, ``roi``, ...), which the
    message then starts with; the CLI names its own flag for it instead (``--depth-scale``).
    """

    def __init__(self, message: str, option: str | None = None) -> None:
        super().__init__(message)
        self.detail, self.option = message, option

    def __str__(self) -> str:
        return f"{self.option}: {self.detail}" if self.option else self.detail

    def named(self, name: str) -> str:
        """The message with ``name`` (e.g. a CLI flag) in place of the option's own name."""
        return f"{name}: {self.detail}" if self.option else self.detail


class InputError(StairlocError):
    """An input file or argument is missing, unreadable or has the wrong shape, dtype or value."""


class ConfigError(StairlocError):
    """A configuration file or field is invalid."""


class ModelFormatError(StairlocError):
    """A model file is not of the expected kind (wrong format, inputs, outputs or weights)."""
