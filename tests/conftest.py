"""Shared fixtures: the embedded descriptor tree and small helpers for writing descriptor files."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def registry():
    from towerkit.descriptors import Registry

    return Registry.from_root(REPO)


@pytest.fixture(scope="session")
def wsss(registry):
    return registry.airport("WSSS")


@pytest.fixture()
def descriptor_tree(tmp_path: Path) -> Path:
    """A writable copy of the repository's airports/ and cameras/."""
    shutil.copytree(REPO / "airports", tmp_path / "airports")
    shutil.copytree(REPO / "cameras", tmp_path / "cameras")
    return tmp_path
