"""Descriptor YAML text: what `airport new`, `camera new` and run directories write.

The document is validated with the same pydantic models a load uses before any text is produced, so a file
towerkit writes is a file towerkit reads back to the same descriptor (same sha256). I/O stays with the caller
(atomic writers); this module only builds text and the paths of a descriptor tree.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ValidationError

from towerkit.descriptors.models import Airport, Camera
from towerkit.errors import DescriptorError, first_validation_problem

M = TypeVar("M", bound=BaseModel)


def airport_path(root: Path, icao: str) -> Path:
    return Path(root) / "airports" / f"{icao}.yaml"


def camera_path(root: Path, icao: str, camera_id: str) -> Path:
    return Path(root) / "cameras" / icao / f"{camera_id}.yaml"


def validated(kind: type[M], document: Mapping[str, Any], where: str) -> M:
    """The descriptor a YAML document describes, or DescriptorError naming `where`, the field and the rule."""
    try:
        return kind.model_validate(dict(document))
    except ValidationError as error:
        raise DescriptorError(f"{where}: {first_validation_problem(error)}") from None


def descriptor_text(document: Mapping[str, Any], header: str = "") -> str:
    """YAML for a descriptor document (key order kept), after an optional comment header."""
    comment = "".join(f"# {line}\n" if line else "#\n" for line in header.splitlines())
    return comment + yaml.safe_dump(dict(document), sort_keys=False, default_flow_style=None, width=120)


def tree_files(airports: list[Airport], cameras: list[Camera]) -> dict[str, str]:
    """Relative path -> YAML text of a descriptor tree holding these descriptors (as a run directory carries them)."""
    files = {f"airports/{a.icao}.yaml": descriptor_text(a.model_dump(mode="json")) for a in airports}
    files.update({f"cameras/{c.airport}/{c.id}.yaml": descriptor_text(c.model_dump(mode="json")) for c in cameras})
    return files
