"""Errors raised by the data layer; every message is one line naming the file or field at fault."""

from __future__ import annotations


class DataError(ValueError):
    """Bad or inconsistent dataset content (a table, a field, a file's bytes)."""


class DataFileNotFoundError(DataError, FileNotFoundError):
    """A file the tables reference, or a table itself, is missing on disk."""
