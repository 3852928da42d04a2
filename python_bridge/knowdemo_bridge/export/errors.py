"""Errors of the dataset writers: every one names what was wrong, so the caller can report it as is.

All derive from ``ExportError``. ``InputError`` (also a ``ValueError``) is a malformed input: a missing key,
a wrong shape or dtype, inconsistent lengths; it names the episode and the key. ``DestinationNotEmpty`` is a
destination that already holds data.
"""

from __future__ import annotations


class ExportError(Exception):
    """Base class of the dataset writers' errors."""


class InputError(ExportError, ValueError):
    """The input does not follow the documented layout."""

    def __init__(self, where: str, message: str) -> None:
        self.where = where
        self.message = message
        super().__init__(f"{where}: {message}")


class DestinationNotEmpty(ExportError):
    """The destination folder or file exists and is not empty."""

    def __init__(self, path: str) -> None:
        self.path = path
        super().__init__(f"destination is not empty: {path}")
