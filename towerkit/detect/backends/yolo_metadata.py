"""What a YOLO ONNX export says about itself, and which of its classes are aircraft.

Ultralytics exports record `names` (a Python dict literal, `{0: 'airplane', ...}`) and `imgsz` (`[640, 640]`, height
then width) in the model's metadata_props; they are read with `ast.literal_eval` (literals only, never code).
Class choice (`resolve_classes`), in order: the classes the user named (names or indices, each checked against the
model); else every class whose name is an aircraft word; else the only class of a one-class model; else COCO's
airplane (index 4) for an unnamed model with at least 5 classes (or an unknown count: end-to-end exports); anything else is an error asking for `classes=`.
"""

from __future__ import annotations

import ast
from collections.abc import Mapping, Sequence
from typing import Any

from towerkit.errors import DetectorError

__all__ = ["AIRCRAFT_NAMES", "COCO_AIRPLANE", "model_metadata", "resolve_classes"]

AIRCRAFT_NAMES = ("airplane", "aeroplane", "aircraft", "plane", "airliner", "jet")
COCO_AIRPLANE = 4


def _literal(text: str | None) -> Any:
    if text is None:
        return None
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError, MemoryError, RecursionError):
        return None


def model_metadata(custom: Mapping[str, str]) -> tuple[dict[int, str] | None, tuple[int, int] | None]:
    """(class names by index, (width, height) input size) from an export's metadata_props; None where absent."""
    names = _literal(custom.get("names"))
    if isinstance(names, (list, tuple)):
        names = dict(enumerate(names))
    if not (isinstance(names, dict) and all(isinstance(k, int) and isinstance(v, str) for k, v in names.items())):
        names = None
    size = _literal(custom.get("imgsz"))
    if isinstance(size, int):
        size = (size, size)
    ok = isinstance(size, (list, tuple)) and len(size) == 2 and all(isinstance(v, int) and v > 0 for v in size)
    return names, ((int(size[1]), int(size[0])) if ok else None)  # imgsz is (height, width)


def _available(names: Mapping[int, str] | None, num_classes: int | None) -> str:
    if names:
        return ", ".join(f"{i}={n}" for i, n in sorted(names.items()))
    return f"indices 0..{num_classes - 1} (the model names none)" if num_classes else "unknown"


def resolve_classes(
    requested: Sequence[int | str] | str | None, names: Mapping[int, str] | None, num_classes: int | None, model: str
) -> list[int] | None:
    """Class indices to keep (None: every class); DetectorError naming the model's classes when a request fails."""
    if requested is None:
        return None
    count = len(names) if names else num_classes
    if requested != "auto":
        by_name = {n.lower(): i for i, n in (names or {}).items()}
        chosen = []
        for item in requested:
            if isinstance(item, str) and not item.isdigit():
                if item.lower() not in by_name:
                    raise DetectorError(f"onnx-yolo: {model} has no class {item!r}; its classes: {_available(names, count)}")
                chosen.append(by_name[item.lower()])
            else:
                index = int(item)
                if count is not None and not 0 <= index < count:
                    raise DetectorError(f"onnx-yolo: {model} has no class {index}; its classes: {_available(names, count)}")
                chosen.append(index)
        return sorted(set(chosen))
    if names:
        aircraft = [i for i, n in sorted(names.items()) if n.lower().strip() in AIRCRAFT_NAMES]
        if aircraft:
            return aircraft
    if count == 1:
        return [0]
    if not names and (count is None or count > COCO_AIRPLANE):  # count unknown: an end-to-end export
        return [COCO_AIRPLANE]
    raise DetectorError(f"onnx-yolo: cannot tell which classes of {model} are aircraft (classes: "
                        f"{_available(names, count)}); set classes=NAME or classes=INDEX")
