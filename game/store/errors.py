"""The store's errors: each names the file or the value refused."""

from __future__ import annotations


class StoreError(Exception):
    """The session database cannot be used; the message names the file."""


class CorruptStoreError(StoreError):
    """The file is not a session database (or is damaged). It is never overwritten."""


class SchemaVersionError(StoreError):
    """The file was written by a newer program version. It is left untouched."""


class FreeTextRefused(ValueError):
    """Free text typed by a person was not stored: the privacy setting does not allow it."""


class SubjectIdError(StoreError, ValueError):
    """A subject ID is not a pseudonymous code."""
