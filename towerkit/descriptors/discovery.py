"""Where descriptors are found, the way git and pytest find their project: an explicit `--root`, then
`$TOWERKIT_ROOT`, then the nearest parent of the working directory holding `airports/`, then the airports shipped
with towerkit (package data in a wheel, the checkout in an editable install).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

ENV_VAR = "TOWERKIT_ROOT"
#: Where a built wheel carries the repository's airports/ and cameras/ (copied at build time by setup.py).
EMBEDDED_DIR = Path(__file__).resolve().parents[1] / "_embedded"
_CHECKOUT = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class DescriptorRoot:
    """A descriptor tree and how it was found (named in messages so a user sees which tree answered)."""

    path: Path
    source: str  # "--root", "$TOWERKIT_ROOT", "working directory", "embedded"

    @property
    def writable(self) -> bool:
        """Whether new descriptors belong here (the shipped copy is never written to)."""
        return self.source != "embedded"


def embedded_root() -> Path:
    """The shipped descriptors: package data in a wheel, else the checkout an editable install runs from."""
    if (EMBEDDED_DIR / "airports").is_dir():
        return EMBEDDED_DIR
    return _CHECKOUT


def project_root(start: Path) -> Path | None:
    """The nearest of `start` and its parents that holds an `airports/` directory."""
    start = start.resolve()
    for candidate in (start, *start.parents):
        if (candidate / "airports").is_dir():
            return candidate
    return None


def find_root(
    root: Path | str | None = None, cwd: Path | None = None, environ: Mapping[str, str] | None = None
) -> DescriptorRoot:
    """The descriptor tree to use, in the order --root, $TOWERKIT_ROOT, working directory's project, embedded."""
    if root is not None:
        return DescriptorRoot(Path(root), "--root")
    env = (os.environ if environ is None else environ).get(ENV_VAR)
    if env:
        return DescriptorRoot(Path(env), f"${ENV_VAR}")
    found = project_root(Path.cwd() if cwd is None else cwd)
    if found is not None:
        return DescriptorRoot(found, "working directory")
    return DescriptorRoot(embedded_root(), "embedded")


def writable_root(root: Path | str | None = None, cwd: Path | None = None) -> Path:
    """Where a new descriptor is written: the discovered project tree, or the working directory (never the
    shipped copy, which an upgrade would replace)."""
    found = find_root(root, cwd)
    return found.path if found.writable else (Path.cwd() if cwd is None else cwd)
