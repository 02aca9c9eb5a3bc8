"""One error hierarchy: every user-facing failure is a TowerkitError (exit code 2 in the CLI).

Each subclass also subclasses the matching builtin so callers can catch either.
"""

from __future__ import annotations

from typing import Any


class TowerkitError(Exception):
    """Base of every error towerkit raises on purpose (bad input, mismatched files)."""


class DescriptorError(TowerkitError, ValueError):
    """An airport or camera descriptor is invalid; `problems` holds one line per problem."""

    def __init__(self, message: str, problems: list[str] | None = None) -> None:
        super().__init__(message)
        self.problems: list[str] = problems if problems is not None else [message]


class DataError(TowerkitError, ValueError):
    """A dataset, CSV or video is missing, malformed or inconsistent."""


class ModelMismatchError(TowerkitError, ValueError):
    """A trained model does not belong to the cameras or airport it is being used with."""


class BundleError(TowerkitError, ValueError):
    """A deployment bundle is malformed, tampered with or unsafe."""


class DetectorError(TowerkitError, LookupError):
    """A detector backend is unknown, broken or misconfigured."""


def first_validation_problem(exc: Any) -> str:
    """'field.path: message' for the first problem of a pydantic ValidationError: the one line a user sees
    (duck-typed, so this module stays free of pydantic)."""
    first = exc.errors()[0]
    field = ".".join(str(p) for p in first["loc"]) or "(document)"
    return f"{field}: {str(first['msg']).removeprefix('Value error, ')}"


def preview(value: object, limit: int = 40) -> str:
    """A user's value for an error message: repr'd, at most `limit` characters of it (a 1 GB CSV cell must not
    be printed whole)."""
    if not isinstance(value, str):
        return repr(value)[:limit]
    return repr(value) if len(value) <= limit else repr(value[:limit]) + f"... ({len(value)} characters)"
