"""Exceptions and exit codes shared by the library and the CLI.

Exceptions are for malformed or unreadable input only; a photo that is
read but shows no identifiable mode is a Result with a non-ok status.
"""
from __future__ import annotations

# Exit codes of every `chladni` command (docs/formats.md).
EXIT_OK = 0            # a result (or every file of a batch gave one)
EXIT_SOME_FAILED = 1   # batch: some files gave no result
EXIT_USAGE = 2         # usage error, unreadable or invalid input
EXIT_NO_MODE = 3       # photo read, but no mode identified
EXIT_INTERNAL = 70     # an unexpected internal error (a bug; --debug shows the traceback)


class ChladniError(Exception):
    """Base class: a fault in the input that a person must fix.

    ``str(err)`` is one line naming the file (when known) and the fault.
    """

    exit_code = EXIT_USAGE
    status = "invalid_input"

    def __init__(self, fault: str, path=None, field: str | None = None):
        self.fault = fault
        self.path = None if path is None else str(path)
        self.field = field
        super().__init__(self._line())

    def _line(self) -> str:
        where = f"{self.path}: " if self.path else ""
        what = f"field '{self.field}': " if self.field else ""
        return f"{where}{what}{self.fault}"


class InputError(ChladniError):
    """An input file or argument is invalid."""


class FormatError(InputError):
    """A rig, board or camera file is malformed (missing field, wrong type, NaN...)."""

    status = "invalid_file"


class UnreadableError(InputError):
    """A photo cannot be read or decoded (missing, empty, truncated, not an image)."""

    status = "unreadable"


class ImageTooLargeError(InputError):
    """An image claims more pixels than the documented limit (a decompression bomb)."""

    status = "too_large"


class ImageTooSmallError(InputError):
    """An image too small to show a plate (e.g. 1 x 1 px): below chladni_vision.io.MIN_SIDE_PX."""

    status = "too_small"
