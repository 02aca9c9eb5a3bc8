"""Options shared by several commands, so each is spelled and explained once."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import typer

ROOT_HELP = (
    "Descriptor tree holding airports/ and cameras/ (default: $TOWERKIT_ROOT, else the nearest parent of the "
    "working directory holding airports/, else the airports shipped with towerkit)"
)
SEED_HELP = "Random seed: the same seed, inputs and --threads give bit-identical results"
JSON_HELP = "Print JSON (one document on stdout) instead of a table"


def root_option() -> Path:
    """`--root`, with the discovery order in its help."""
    return typer.Option(None, "--root", help=ROOT_HELP)


def parse_numbers(text: str, option: str, names: tuple[str, ...]) -> tuple[float, ...]:
    """'1.35,103.99,7' -> floats, or a one-line DataError naming the option and the expected form."""
    from towerkit.errors import DataError

    parts = [p.strip() for p in str(text).split(",")]
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != len(names) or not all(map(math.isfinite, values)):
        raise DataError(f"{option}: expected {','.join(names)} as {len(names)} numbers separated by commas (got {text!r})")
    return values


def parse_size(text: str, option: str = "--size") -> tuple[int, int]:
    """'1920x1080' -> (width_px, height_px)."""
    from towerkit.errors import DataError

    width, sep, height = str(text).lower().partition("x")
    if not sep or not width.strip().isdigit() or not height.strip().isdigit():
        raise DataError(f"{option}: expected WIDTHxHEIGHT in pixels, e.g. 1920x1080 (got {text!r})")
    return int(width), int(height)


def print_json(document: object) -> None:
    """One JSON document on stdout (for `--json`): plain print, so no console markup or wrapping touches it."""
    import json

    print(json.dumps(document, indent=2))


def validate_each(paths: list[Path], check: Callable[[Path], str]) -> None:
    """Run `check(path)` (returns the ok line, raises DescriptorError) on every file and print its line; collect every
    file's problems before failing, so one run shows all of them (exit 2 through the CLI boundary)."""
    from rich.console import Console

    from towerkit.errors import DescriptorError

    console = Console(soft_wrap=True)
    problems: list[str] = []
    for path in paths:
        try:
            console.print(f"ok: {path} ({check(path)})")
        except DescriptorError as error:
            problems.extend(error.problems)
    if problems:
        raise DescriptorError("\n".join(problems), problems)
