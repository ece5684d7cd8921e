"""Errors raised for bad input.

Every error a user can cause by giving bodycorr a bad file or bad arguments is an
:class:`InputError`. Its message is one line that names the file, says what is wrong and
what to do. The command line prints that line and exits with code 2.
"""
from __future__ import annotations


class InputError(ValueError):
    """Bad input given to bodycorr (a file, an argument, a database)."""

    def __init__(self, message: str, path: object | None = None, hint: str | None = None):
        self.path = None if path is None else str(path)
        self.problem = message
        self.hint = hint
        text = message
        if self.path:
            text = f"{self.path}: {text}"
        if hint:
            text = f"{text} ({hint})"
        super().__init__(text)


class MissingFileError(InputError):
    """The file does not exist or cannot be read."""


class CorruptFileError(InputError):
    """The file exists but cannot be parsed as the format it claims to be."""


class UnsupportedFormatError(InputError):
    """The file extension or content is of a format bodycorr does not read."""


class PointCloudError(InputError):
    """The file holds points but no faces: bodycorr needs a triangle mesh."""


class EmptyMeshError(InputError):
    """The mesh has no usable vertices or faces."""


class NonFiniteError(InputError):
    """The mesh has NaN or infinite coordinates."""


class UnitsError(InputError):
    """The units are unknown, or the extent does not fit a human in any supported unit."""


class NotHumanError(InputError):
    """The shape cannot be a human body (wrong proportions or topology)."""


class SchemaError(InputError):
    """A JSON or NPZ record does not follow its schema."""


class LandmarkError(InputError):
    """A landmark file or table is incomplete or inconsistent."""
