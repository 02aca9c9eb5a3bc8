"""The training extra: which commands need it, and the one-line error a tower install gets without it.

`pip install towerkit` is the tower (descriptors, detection, bundles, runtime); `pip install 'towerkit[train]'` adds
torch and what simulation, training, evaluation and bundle building import. Train-side commands import those inside
their bodies, so `towerkit --help` and the tower's commands work without them; `train_side` wraps such a command so
that it checks first and stops with exit 2 and one line naming the extra, instead of an ImportError halfway through.
"""

from __future__ import annotations

import functools
import importlib.util
from collections.abc import Callable
from typing import Any

import typer

from towerkit.errors import TowerkitError

#: Import names of the `train` extra's packages (pyproject.toml [project.optional-dependencies] train).
TRAIN_EXTRA_MODULES = ("torch", "safetensors", "matplotlib", "openap", "scipy")
INSTALL_HINT = "pip install 'towerkit[train]'"


class MissingExtraError(TowerkitError):
    """A train-side command ran on an install without the training extra."""


def missing_train_modules() -> list[str]:
    """The training extra's import names that this environment cannot import."""
    return [name for name in TRAIN_EXTRA_MODULES if importlib.util.find_spec(name) is None]


def require_train_extra(command: str) -> None:
    """Raise MissingExtraError (exit 2) when `towerkit COMMAND` cannot run here."""
    missing = missing_train_modules()
    if missing:
        raise MissingExtraError(
            f"`towerkit {command}` needs the training extra ({', '.join(missing)} not installed): {INSTALL_HINT}"
        )


def train_side(command: str, callback: Callable[..., Any]) -> Callable[..., Any]:
    """`callback` (a typer command) preceded by the extra check; typer reads the wrapped signature."""

    @functools.wraps(callback)
    def checked(*args: Any, **kwargs: Any) -> Any:
        require_train_extra(command)
        return callback(*args, **kwargs)

    checked.needs_train_extra = True  # type: ignore[attr-defined]
    return checked


def train_side_group(group: typer.Typer, name: str) -> typer.Typer:
    """Mark every command of a typer group (`towerkit NAME ...`) as train-side."""
    for info in group.registered_commands:
        command = info.name or (info.callback.__name__ if info.callback else "")
        info.callback = train_side(f"{name} {command}", info.callback)
    return group
