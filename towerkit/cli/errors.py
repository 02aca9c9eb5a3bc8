"""Map library errors to one line on stderr and an exit code (2: the user's input; 1: an internal error)."""

from __future__ import annotations

import os
import sys

from towerkit.errors import TowerkitError


def report_and_exit(error: BaseException) -> None:
    """Print a TowerkitError (one line per problem) and exit 2; anything else is internal (exit 1)."""
    if isinstance(error, TowerkitError):
        for line in str(error).splitlines() or [type(error).__name__]:
            print(f"error: {line}", file=sys.stderr)
        raise SystemExit(2)
    if os.environ.get("TOWERKIT_DEBUG"):
        raise error
    print(f"internal error: {type(error).__name__}: {error} (set TOWERKIT_DEBUG=1 for the traceback)", file=sys.stderr)
    raise SystemExit(1)
